#!/usr/bin/env bash
# aloft's MAVLink codec against node-mavlink, an independent implementation
# generated from the same definitions, in both directions: 1000 random
# messages of each type encoded by one side must be parsed and re-encoded
# byte for byte by the other.
#   tests/clients/mavlink_crosscheck_test.sh TOOL NODE_DIR
set -euo pipefail
tool=$1
node_dir=$2
if [ ! -d "$node_dir/node_modules/node-mavlink" ]; then
  echo "node-mavlink is not installed in $node_dir: run scripts/setup.sh"
  exit 1
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
node "$node_dir/mavlink_crosscheck.mjs" generate "$work/node.txt" 1000 7
"$tool" check "$work/node.txt"
"$tool" generate "$work/aloft.txt" 1000 11
node "$node_dir/mavlink_crosscheck.mjs" check "$work/aloft.txt"
echo "2 passed, 0 failed"
