#!/usr/bin/env bash
# Hardening checks (issue 10), self-contained; `.ci/run` calls it after the tests.
#  1. schemathesis (`st run --checks all`) against the OpenAPI document served by a real
#     coordinator + web on loopback (multicast scouting is always off in wire::session):
#     any failure fails CI.
#  2. every cargo-fuzz target in fuzz/ for FUZZ_SECONDS (default 30) each: any crash fails CI.
# Needs the dev binaries (target/debug/{coordinator,web}; built here if missing), python3 with
# venv, and the nightly toolchain for cargo-fuzz (installed here only when missing).
set -euo pipefail
cd "$(dirname "$0")/.."

FUZZ_SECONDS="${FUZZ_SECONDS:-30}"
VENV="${HARDENING_VENV:-target/hardening-venv}"
# Schemathesis' own time budget (s); it stops generating when spent.
ST_SECONDS="${ST_SECONDS:-90}"

log() { printf '\n=== %s (%s)\n' "$*" "$(date -u +%H:%M:%S)"; }

pids=()
work="$(mktemp -d)"
cleanup() {
  for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT

free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

log "schemathesis in a venv ($VENV)"
if [ ! -x "$VENV/bin/st" ]; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet --disable-pip-version-check "schemathesis>=4.32,<5"
fi
"$VENV/bin/st" --version

if [ ! -x target/debug/coordinator ] || [ ! -x target/debug/web ] || [ ! -x target/debug/agent ]; then
  log "build (the feature set of .ci/run)"
  cargo build --workspace --bins --tests
fi

log "coordinator + two agents + web on loopback"
zport="$(free_port)"
prefix="hardening-$$"
target/debug/coordinator --prefix "$prefix" --listen "tcp/127.0.0.1:$zport" 2>"$work/coordinator.log" &
pids+=("$!")
coordinator_pid="$!"
target/debug/web --connect "tcp/127.0.0.1:$zport" --prefix "$prefix" --listen 127.0.0.1:0 \
  >"$work/web.out" 2>"$work/web.log" &
pids+=("$!")
web_pid="$!"
# Two agents, so that a schema-valid mission with one follower is started for real (201) and
# the stateful phase reaches the mission routes.
for id in 1 2; do
  target/debug/agent --id "$id" --connect "tcp/127.0.0.1:$zport" --prefix "$prefix" 2>"$work/agent-$id.log" &
  pids+=("$!")
done
addr=""
for _ in $(seq 1 300); do
  addr="$(sed -n 's|^web: listening on http://||p' "$work/web.out" | head -n 1)"
  [ -n "$addr" ] && break
  kill -0 "$web_pid" 2>/dev/null || { cat "$work/web.log"; echo "web exited"; exit 1; }
  sleep 0.1
done
[ -n "$addr" ] || { echo "web did not listen within 30 s"; exit 1; }
echo "web on http://$addr, zenoh on tcp/127.0.0.1:$zport, prefix $prefix"

log "schemathesis: st run --checks all"
# schemathesis.toml (repository root) documents the one exception to the default checks.
status=0
"$VENV/bin/st" run "http://$addr/api/openapi.json" --checks all --workers 1 --exclude-path-regex '/(telemetry|progress)$' \
  --max-time "$ST_SECONDS" --request-timeout 10 --suppress-health-check all \
  --report junit --report-dir "$work/st-report" || status=$?
for name in coordinator web; do
  pid_var="${name}_pid"
  if ! kill -0 "${!pid_var}" 2>/dev/null; then
    echo "$name died during the schemathesis run:"; tail -n 50 "$work/$name.log"; exit 1
  fi
done
if grep -q "panicked" "$work/web.log" "$work/coordinator.log"; then
  echo "a handler panicked (caught, but a bug):"; grep -A5 "panicked" "$work/web.log" "$work/coordinator.log"; exit 1
fi
[ "$status" = 0 ] || { echo "schemathesis found failures (exit $status)"; exit "$status"; }

log "fuzzing: every target for ${FUZZ_SECONDS} s"
if ! rustup toolchain list | grep -q '^nightly'; then
  echo "the nightly toolchain is missing (rustup toolchain install nightly --profile minimal)"; exit 1
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
  cargo install cargo-fuzz --locked
fi
cd fuzz
# Memory-safe code (unsafe is forbidden): no sanitizer, which halves build and run time; the
# fuzzers look for panics, aborts, timeouts and runaway allocations.
cargo +nightly fuzz build --sanitizer none
for target in $(cargo +nightly fuzz list); do
  log "fuzz $target"
  mkdir -p "corpus/$target" "seeds/$target"
  # seeds/: inputs that once crashed a target (regressions) and valid starting points, run first.
  if ! cargo +nightly fuzz run --sanitizer none "$target" "corpus/$target" "seeds/$target" -- \
    -max_total_time="$FUZZ_SECONDS" -rss_limit_mb=2048 -malloc_limit_mb=512 -timeout=10 \
    -print_final_stats=1 >"$work/fuzz-$target.log" 2>&1; then
    tail -n 60 "$work/fuzz-$target.log"; echo "fuzz target $target failed"; exit 1
  fi
  grep -E "^(#[0-9]+ *DONE|stat::number_of_executed_units|stat::peak_rss_mb)" "$work/fuzz-$target.log" || true
done

log "hardening done"
