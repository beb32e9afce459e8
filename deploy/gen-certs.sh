#!/usr/bin/env bash
# gen-certs.sh: the certificates and credentials of the TLS + user/password deployment
# (docker-compose.tls.yml, zenohd-tls.json5, zenoh-client-tls.json5). Needs openssl.
#
#     deploy/gen-certs.sh [OUT_DIR] [SAN ...]
#
# OUT_DIR defaults to deploy/certs (git-ignored). Each SAN is an extra name of the router in
# openssl's form, e.g. DNS:swarm.example.org or IP:192.0.2.10, for clients on other machines;
# the router's certificate always names zenoh (the compose service), localhost and 127.0.0.1.
#
# Writes, keeping any file that already exists (delete OUT_DIR to start over):
#   ca.pem                  private CA certificate (10 years): every client trusts it
#   ca-key.pem              its key: only needed to issue new certificates; keep it private
#   router.pem              the router's certificate (2 years), signed by the CA
#   router-key.pem          its key (P-256)
#   users.txt               the router's user/password dictionary: `swarm:PASSWORD`
#   zenoh-client-tls.json5  deploy/zenoh-client-tls.json5 with that password filled in
# The password is SWARM_ZENOH_PASSWORD if set, otherwise 32 random hex digits.
# Keys and users.txt are mode 600 (the zenohd container reads them as root); ca.pem and the
# client config are world-readable, because the swarm containers run as uid 10001.
set -euo pipefail

here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/certs}"
[ $# -gt 0 ] && shift
command -v openssl >/dev/null || { echo "gen-certs.sh: openssl is required" >&2; exit 1; }
mkdir -p "$out"
cd "$out"
umask 077

san="DNS:zenoh,DNS:localhost,IP:127.0.0.1"
for extra in "$@"; do san="$san,$extra"; done

if [ ! -f ca-key.pem ] || [ ! -f ca.pem ]; then
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out ca-key.pem
    openssl req -x509 -new -key ca-key.pem -sha256 -days 3650 -subj "/CN=swarm deployment CA" \
        -addext "basicConstraints=critical,CA:TRUE" \
        -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -out ca.pem
    chmod 644 ca.pem
    echo "gen-certs.sh: wrote $out/ca.pem"
fi

if [ ! -f router-key.pem ] || [ ! -f router.pem ]; then
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out router-key.pem
    openssl req -new -key router-key.pem -subj "/CN=zenoh" -out router.csr
    printf '%s\n' "subjectAltName=$san" "basicConstraints=critical,CA:FALSE" \
        "keyUsage=critical,digitalSignature" "extendedKeyUsage=serverAuth" > router.ext
    openssl x509 -req -in router.csr -CA ca.pem -CAkey ca-key.pem -sha256 -days 730 \
        -set_serial "0x$(openssl rand -hex 16)" -extfile router.ext -out router.pem
    rm -f router.csr router.ext
    chmod 644 router.pem
    echo "gen-certs.sh: wrote $out/router.pem for $san"
fi

if [ ! -f users.txt ]; then
    password="${SWARM_ZENOH_PASSWORD:-$(openssl rand -hex 16)}"
    case "$password" in *[!A-Za-z0-9._~-]*) echo "gen-certs.sh: use only A-Z a-z 0-9 . _ ~ - in SWARM_ZENOH_PASSWORD" >&2; exit 1 ;; esac
    printf 'swarm:%s\n' "$password" > users.txt
    echo "gen-certs.sh: wrote $out/users.txt (user swarm)"
fi

if [ ! -f zenoh-client-tls.json5 ]; then
    password="$(sed -n 's/^swarm://p' users.txt | head -n 1)"
    sed "s/@SWARM_ZENOH_PASSWORD@/$password/" "$here/zenoh-client-tls.json5" > zenoh-client-tls.json5
    chmod 644 zenoh-client-tls.json5
    echo "gen-certs.sh: wrote $out/zenoh-client-tls.json5"
fi
