#!/bin/sh
# Entrypoint of the swarm image: runs its arguments with `exec`, so the program is the process
# that receives docker's SIGTERM (every binary of the system stops cleanly on it).
#
# An `agent` started without `--id` gets one here, so `docker compose up --scale agent=N`
# needs no hand editing:
#   - AGENT_ID, when set, is used as is;
#   - otherwise the id is the POSIX `cksum` (CRC-32, a u32 in decimal) of the container's
#     hostname, which docker sets to the container id: distinct containers get distinct ids
#     (a collision among N agents has probability about N^2 / 2^33: 1e-6 for 100 agents), and
#     a restarted container keeps its id.
# The id is printed on stderr before the agent starts, and the coordinator's roster shows it
# (`swarm mission status`). The lowest live id leads unless the mission names a leader.
#
# SWARM_DRY_RUN=1 prints the command instead of running it (used by the deploy tests).
set -eu

agent_id_from_hostname() {
    host="${HOSTNAME:-$(cat /proc/sys/kernel/hostname)}"
    crc="$(printf '%s' "$host" | cksum)"
    echo "${crc%% *}"
}

if [ "${1:-}" = agent ]; then
    case " $* " in
        *" --id "* | *" --id="*) ;;
        *)
            shift
            id="${AGENT_ID:-$(agent_id_from_hostname)}"
            echo "swarm-entrypoint: agent id $id (hostname ${HOSTNAME:-?})" >&2
            set -- agent --id "$id" "$@"
            ;;
    esac
fi

if [ "${SWARM_DRY_RUN:-0}" = 1 ]; then
    printf '%s\n' "$@"
    exit 0
fi
exec "$@"
