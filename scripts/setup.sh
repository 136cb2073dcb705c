#!/usr/bin/env bash
# Installs the Debian packages aloft needs (deploy/apt-packages.txt), and the
# npm packages of the tests that check aloft against independent
# implementations (tests/clients/node, from its lockfile), and nothing else.
# Idempotent and non-interactive: packages already present are skipped, and
# apt-get update runs once, only when something is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

# Node.js and npm: the machine's own when present, else Debian's.
node_packages=()
command -v node >/dev/null || node_packages+=(nodejs)
command -v npm >/dev/null || node_packages+=(npm)

# npm ci once per lockfile: node_modules keeps a copy of the lockfile it was
# installed from.
npm_install() {
  local dir=tests/clients/node
  cmp -s "$dir/package-lock.json" "$dir/node_modules/.installed-from.json" && return
  echo "setup: npm ci in $dir"
  (cd "$dir" && npm ci --silent --no-audit --no-fund)
  cp "$dir/package-lock.json" "$dir/node_modules/.installed-from.json"
}

mapfile -t packages < <(grep -vE '^\s*(#|$)' deploy/apt-packages.txt)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
missing+=("${node_packages[@]}")
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages present"
  npm_install
  exit 0
fi
echo "setup: installing ${#missing[@]} packages: ${missing[*]}"
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
npm_install
