#!/usr/bin/env python3
"""Subscribe to every agent's state under one prefix and print each decoded AgentState.

Needs the PyPI package eclipse-zenoh (`pip install eclipse-zenoh`, `import zenoh`, 1.x).

    python3 subscribe.py --connect tcp/127.0.0.1:7447 --prefix fleet-1 --count 10

Multicast scouting is off: the session only talks to the --connect endpoint(s). A payload that
does not decode is counted and reported on stderr, never fatal.
"""

import argparse
import json
import os
import sys
import time

import zenoh

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from decode_state import DecodeError, decode_agent_state, position_m  # noqa: E402


def open_session(endpoints: list) -> "zenoh.Session":
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("connect/endpoints", json.dumps(endpoints))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--connect", action="append", required=True,
                        help="Zenoh endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)")
    parser.add_argument("--prefix", default="*",
                        help="deployment prefix (default *: every prefix)")
    parser.add_argument("--count", type=int, default=0,
                        help="exit after N decoded states (default 0: run until interrupted)")
    parser.add_argument("--timeout", type=float, default=0.0,
                        help="exit with status 1 after S seconds without reaching --count")
    parser.add_argument("--json", action="store_true", help="print each state as one JSON line")
    args = parser.parse_args(argv)

    key = f"swarm/{args.prefix}/agent/*/state"
    deadline = time.monotonic() + args.timeout if args.timeout > 0 else None
    received = 0
    decode_errors = 0
    with open_session(args.connect) as session:
        subscriber = session.declare_subscriber(key)
        print(f"subscribed to {key}", file=sys.stderr)
        try:
            while args.count <= 0 or received < args.count:
                if deadline is not None and time.monotonic() > deadline:
                    print(f"timeout: {received} states received", file=sys.stderr)
                    return 1
                sample = subscriber.try_recv()
                if sample is None:
                    time.sleep(0.01)
                    continue
                try:
                    state = decode_agent_state(sample.payload.to_bytes())
                except DecodeError as e:
                    decode_errors += 1
                    print(f"{sample.key_expr}: dropped payload ({e}); "
                          f"{decode_errors} decode errors", file=sys.stderr)
                    continue
                received += 1
                if args.json:
                    print(json.dumps({"key": str(sample.key_expr), **state}), flush=True)
                else:
                    x, y, z = position_m(state)
                    err = state["formation_error_m"]
                    err_text = "-" if err is None else f"{err:.3f} m"
                    print(f"{sample.key_expr} agent={state['agent']} step={state['step']} "
                          f"t={state['time_s']:.3f}s p=({x:.3f}, {y:.3f}, {z:.3f}) "
                          f"mode={state['mode']} role={state['role']} "
                          f"formation_error={err_text}", flush=True)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
