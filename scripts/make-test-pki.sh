#!/usr/bin/env bash
# Makes a throwaway PKI for the tests and the demo, in DIR:
#   ca.pem                      the CA that signs the rest
#   server.pem, server.key      the server (localhost, 127.0.0.1)
#   client.pem, client.key      a client of that CA (mutual TLS)
#   other-ca.pem, other-client.pem, other-client.key
#                               a client of another CA, which the server must refuse
# Keys are P-256, valid for two days. Nothing here is for production use.
set -euo pipefail
dir=${1:?usage: make-test-pki.sh DIR}
mkdir -p "$dir"
cd "$dir"

ca() {  # NAME CN
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 2 \
    -subj "/CN=$2" -keyout "$1.key" -out "$1.pem" 2>/dev/null
}
leaf() {  # NAME CA CN EXTENSIONS
  openssl req -new -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
    -subj "/CN=$3" -keyout "$1.key" -out "$1.csr" 2>/dev/null
  printf '%s\n' "$4" > "$1.ext"
  openssl x509 -req -in "$1.csr" -CA "$2.pem" -CAkey "$2.key" -CAcreateserial -days 2 \
    -extfile "$1.ext" -out "$1.pem" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
}

ca ca "aloft test CA"
leaf server ca localhost $'subjectAltName=DNS:localhost,IP:127.0.0.1\nextendedKeyUsage=serverAuth'
leaf client ca "aloft test client" 'extendedKeyUsage=clientAuth'
ca other-ca "another CA"
leaf other-client other-ca "a stranger" 'extendedKeyUsage=clientAuth'
chmod 600 ./*.key
