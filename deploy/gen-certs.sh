#!/usr/bin/env bash
# gen-certs.sh: the certificates and credentials of the secure deployment
# (docker-compose.secure.yml, zenohd-secure.json5: mTLS, one certificate per role and per agent,
# access control) and of the older TLS + shared user/password variant (docker-compose.tls.yml).
# Needs openssl.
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
#   NAME.pem, NAME-key.pem  a client certificate (2 years) whose common name is NAME, the role
#                           the router's access control grants (wire::acl, WIRE.md section 8):
#                           coordinator, operator, web, watcher, agent-ID for each id of
#                           SWARM_AGENTS (default "1 2 3 4") and worker-ID (campaign
#                           workers) for each id of SWARM_WORKERS (default "1 2")
#   NAME.json5              the zenoh client config of NAME inside the containers (certificates
#                           under SWARM_CERTS_DIR, default /etc/swarm/certs)
#   NAME.host.json5         the same with the paths of OUT_DIR, for clients on this machine
#   web-token               the web service's bearer token (32 random hex digits)
# The password is SWARM_ZENOH_PASSWORD if set, otherwise 32 random hex digits.
# The CA and router keys and users.txt are mode 600 (the zenohd container reads them as root).
# The swarm containers run as uid 10001 and read their own key and the token through a bind
# mount, so those files are mode 644 inside OUT_DIR, which is mode 700: nobody else on the host
# can reach them. ca.pem and the client configs are world-readable.
set -euo pipefail

here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/certs}"
[ $# -gt 0 ] && shift
command -v openssl >/dev/null || { echo "gen-certs.sh: openssl is required" >&2; exit 1; }
mkdir -p "$out"
chmod 700 "$out"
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

# The secure variant: one client certificate per principal, its role as the common name.
agents="${SWARM_AGENTS:-1 2 3 4}"
certs_dir="${SWARM_CERTS_DIR:-/etc/swarm/certs}"
principals="coordinator operator web watcher"
for id in $agents; do
    case "$id" in
        '' | *[!0-9]* | 0?*) echo "gen-certs.sh: agent id $id in SWARM_AGENTS is not a canonical u32" >&2; exit 1 ;;
    esac
    principals="$principals agent-$id"
done
for id in ${SWARM_WORKERS-1 2}; do
    case "$id" in
        '' | *[!0-9]* | 0?*) echo "gen-certs.sh: worker id $id in SWARM_WORKERS is not a canonical u32" >&2; exit 1 ;;
    esac
    principals="$principals worker-$id"
done
host_dir="$(pwd)"
for name in $principals; do
    if [ ! -f "$name-key.pem" ] || [ ! -f "$name.pem" ]; then
        openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$name-key.pem"
        openssl req -new -key "$name-key.pem" -subj "/CN=$name" -out "$name.csr"
        printf '%s\n' "basicConstraints=critical,CA:FALSE" "keyUsage=critical,digitalSignature" \
            "extendedKeyUsage=clientAuth" > "$name.ext"
        openssl x509 -req -in "$name.csr" -CA ca.pem -CAkey ca-key.pem -sha256 -days 730 \
            -set_serial "0x$(openssl rand -hex 16)" -extfile "$name.ext" -out "$name.pem" 2>/dev/null
        rm -f "$name.csr" "$name.ext"
        chmod 644 "$name.pem" "$name-key.pem"
        echo "gen-certs.sh: wrote $out/$name.pem (CN=$name)"
    fi
    for variant in "$name.json5:$certs_dir" "$name.host.json5:$host_dir"; do
        file="${variant%%:*}"
        dir="${variant#*:}"
        if [ ! -f "$file" ]; then
            {
                echo "// The zenoh client config of $name, written by gen-certs.sh from zenoh-client-mtls.json5."
                sed -e '/^\/\//d' -e "s|@CERTS@|$dir|g" -e "s|@NAME@|$name|g" "$here/zenoh-client-mtls.json5"
            } > "$file"
            chmod 644 "$file"
        fi
    done
done

# The coordinator's command key (wire::auth): agents that hold it refuse untagged commands.
if [ ! -f command.key ]; then
    openssl rand -hex 32 > command.key
    chmod 644 command.key
    echo "gen-certs.sh: wrote $out/command.key"
fi
if [ ! -f web-token ]; then
    openssl rand -hex 16 > web-token
    chmod 644 web-token
    echo "gen-certs.sh: wrote $out/web-token"
fi
