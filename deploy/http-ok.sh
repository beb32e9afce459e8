#!/bin/bash
# http-ok HOST:PORT PATH: exits 0 when `GET PATH` answers 2xx within 3 s, 1 otherwise.
# The web service's health check; bash's /dev/tcp keeps curl out of the runtime image.
set -u
addr="${1:?usage: http-ok HOST:PORT PATH}"
path="${2:-/}"
host="${addr%:*}"
port="${addr##*:}"
exec 3<>"/dev/tcp/$host/$port" || exit 1
printf 'GET %s HTTP/1.0\r\nHost: %s\r\nConnection: close\r\n\r\n' "$path" "$addr" >&3
IFS= read -r -t 3 status <&3 || exit 1
case "$status" in
    HTTP/1.?" 2"*) exit 0 ;;
    *) echo "http-ok: $addr$path answered: $status" >&2; exit 1 ;;
esac
