#!/usr/bin/env bash
# A certificate authority and the router's certificate for the TLS override
# (deploy/compose/tls.yml; `make up TLS=1` runs this when DIR holds none):
#   deploy/compose/make-certs.sh DIR [NAME ...]
# Each NAME is a host name or an IP address by which other machines reach the router
# (10.0.0.5, main.lan); `router`, `localhost` and 127.0.0.1 are always in. Writes
# DIR/ca.pem (give it to every machine that connects), DIR/router.pem and
# DIR/router.key (the router's own; the key and the CA's key are private to their
# owner), X.509 v3 as Zenoh requires. Keeps certificates DIR already holds.
set -euo pipefail
dir=${1:?usage: make-certs.sh DIR [NAME ...]}
shift
if [ -f "$dir/router.pem" ]; then
  echo "$dir already holds certificates (remove it to make new ones)"; exit 0
fi
command -v openssl >/dev/null || { echo "make-certs.sh: openssl is not installed" >&2; exit 2; }
san="DNS:router,DNS:localhost,IP:127.0.0.1"
for name in "$@"; do
  if [[ $name =~ ^[0-9.]+$ || $name == *:* ]]; then san="$san,IP:$name"; else san="$san,DNS:$name"; fi
done
mkdir -p "$dir"
umask 077
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
openssl req -x509 -newkey rsa:3072 -nodes -days 825 -subj "/CN=islandgp CA" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -keyout "$work/ca.key" -out "$work/ca.pem" 2>/dev/null
openssl req -newkey rsa:3072 -nodes -subj "/CN=router" \
  -keyout "$work/router.key" -out "$work/router.csr" 2>/dev/null
printf 'basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=%s\n' \
  "$san" > "$work/ext.cnf"
openssl x509 -req -in "$work/router.csr" -CA "$work/ca.pem" -CAkey "$work/ca.key" \
  -CAcreateserial -days 825 -extfile "$work/ext.cnf" -out "$work/router.pem" 2>/dev/null
chmod 644 "$work/ca.pem" "$work/router.pem"
mv "$work/ca.key" "$work/ca.pem" "$work/router.key" "$work/router.pem" "$dir/"
echo "certificates in $dir for $san"
