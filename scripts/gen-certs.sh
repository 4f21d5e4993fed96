#!/usr/bin/env bash
# Make the certificates of an ActiveVital deployment: one private CA, the robot router's server
# certificate and one client certificate per identity that connects to the router over TLS.
#
#   scripts/gen-certs.sh [-o DIR] [-a ROUTER_ADDRESS]... [-d DAYS] [IDENTITY]...
#
#   -o DIR              where to write (default: ./certs); created with mode 700
#   -a ROUTER_ADDRESS   an IP address or DNS name the second computer uses to reach the robot's router
#                       (repeatable); 127.0.0.1, ::1, localhost and activevital-router are always in
#   -d DAYS             validity of the new certificates (default 825)
#   IDENTITY            client identities (default: vision viewer); each becomes the certificate's
#                       common name, which the router's access control matches (deploy/zenoh/)
#
# Writes ca.pem / ca-key.pem (kept when they already exist, so identities can be added later),
# router.pem / router-key.pem, and IDENTITY.pem / IDENTITY-key.pem. Every certificate is X.509 v3
# with a subjectAltName; the router's has extendedKeyUsage serverAuth (and clientAuth), a client's
# clientAuth. Keys are EC P-256 in PKCS#8 PEM, readable by the owner only.
set -euo pipefail

out=certs
days=825
addresses=()
while getopts "o:a:d:h" opt; do
  case "$opt" in
    o) out="$OPTARG" ;;
    a) addresses+=("$OPTARG") ;;
    d) days="$OPTARG" ;;
    h) sed -n '2,17p' "$0"; exit 0 ;;
    *) echo "gen-certs: see $0 -h" >&2; exit 2 ;;
  esac
done
shift $((OPTIND - 1))
identities=("$@")
[ ${#identities[@]} -gt 0 ] || identities=(vision viewer)

command -v openssl >/dev/null 2>&1 || { echo "gen-certs: openssl not found" >&2; exit 1; }
for name in "${identities[@]}"; do
  if ! [[ "$name" =~ ^[A-Za-z0-9][A-Za-z0-9_.-]{0,62}$ ]] || [ "$name" = router ] || [ "$name" = ca ]; then
    echo "gen-certs: identity '$name' must be letters, digits, '.', '_' or '-' (and not router or ca)" >&2
    exit 2
  fi
done

umask 077
mkdir -p "$out"
chmod 700 "$out"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

if [ ! -f "$out/ca.pem" ] || [ ! -f "$out/ca-key.pem" ]; then
  openssl req -x509 -new -nodes -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 \
    -keyout "$out/ca-key.pem" -out "$out/ca.pem" -days 3650 -subj "/O=ActiveVital/CN=ActiveVital deployment CA" \
    -addext "basicConstraints=critical,CA:TRUE,pathlen:0" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -addext "subjectKeyIdentifier=hash" 2>/dev/null
  echo "gen-certs: new CA $out/ca.pem"
fi

# issue NAME SAN EKU: a key and a CA-signed v3 certificate for NAME.
issue() {
  local name="$1" san="$2" eku="$3"
  openssl req -new -nodes -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 \
    -keyout "$out/$name-key.pem" -out "$tmp/$name.csr" -subj "/O=ActiveVital/CN=$name" 2>/dev/null
  cat >"$tmp/$name.ext" <<EXT
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature,keyEncipherment
extendedKeyUsage=$eku
subjectAltName=$san
subjectKeyIdentifier=hash
authorityKeyIdentifier=keyid,issuer
EXT
  openssl x509 -req -in "$tmp/$name.csr" -CA "$out/ca.pem" -CAkey "$out/ca-key.pem" -CAcreateserial \
    -CAserial "$tmp/ca.srl" -out "$out/$name.pem" -days "$days" -sha256 -extfile "$tmp/$name.ext" 2>/dev/null
  openssl verify -CAfile "$out/ca.pem" "$out/$name.pem" >/dev/null
  chmod 600 "$out/$name-key.pem"
  chmod 644 "$out/$name.pem"
  echo "gen-certs: $out/$name.pem ($eku; $san)"
}

san="DNS:activevital-router,DNS:localhost,IP:127.0.0.1,IP:::1"
for a in "${addresses[@]}"; do
  if [[ "$a" =~ ^[0-9.]+$ ]] || [[ "$a" == *:* ]]; then san="$san,IP:$a"; else san="$san,DNS:$a"; fi
done
issue router "$san" "serverAuth,clientAuth"
for name in "${identities[@]}"; do
  issue "$name" "DNS:$name" "clientAuth"
done
chmod 644 "$out/ca.pem"
