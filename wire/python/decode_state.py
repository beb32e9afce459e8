#!/usr/bin/env python3
"""Pure-Python decoder for the swarm's AgentState payload, written from WIRE.md alone.

No postcard library: a hand-written reader for the few postcard rules the message uses
(LEB128 varints, little-endian f64, Option tags, enum indices, fixed arrays).

    python3 decode_state.py --selftest     # decode the WIRE.md example and check every field
    python3 decode_state.py HEX            # decode one payload given as hex, print it as JSON
"""

import argparse
import json
import struct
import sys

SCHEMA_VERSION = 4

MODES = ["Idle", "Waiting", "Flying", "Hold", "Done", "Landing", "Landed"]
ROLES = ["Leader", "Follower", "Unassigned"]

U32_MAX = (1 << 32) - 1
U64_MAX = (1 << 64) - 1


class DecodeError(ValueError):
    """The payload is not a valid AgentState of this schema version."""


class Reader:
    """Reads postcard primitives from a byte string, front to back."""

    def __init__(self, data: bytes):
        self.data = data
        self.pos = 0

    def take(self, n: int) -> bytes:
        if self.pos + n > len(self.data):
            raise DecodeError(f"unexpected end at byte {self.pos} (wanted {n} more)")
        chunk = self.data[self.pos:self.pos + n]
        self.pos += n
        return chunk

    def u8(self) -> int:
        return self.take(1)[0]

    def varint(self, max_value: int) -> int:
        """Unsigned LEB128: 7 bits per byte, least significant first, high bit = more."""
        max_bytes = (max_value.bit_length() + 6) // 7
        value = 0
        for i in range(max_bytes):
            byte = self.u8()
            value |= (byte & 0x7F) << (7 * i)
            if byte & 0x80 == 0:
                if value > max_value:
                    raise DecodeError(f"varint {value} out of range")
                return value
        raise DecodeError(f"varint longer than {max_bytes} bytes")

    def u32(self) -> int:
        return self.varint(U32_MAX)

    def u64(self) -> int:
        return self.varint(U64_MAX)

    def f64(self) -> float:
        return struct.unpack("<d", self.take(8))[0]

    def f64s(self, n: int) -> list:
        """A fixed-size array: n elements, no length prefix."""
        return [self.f64() for _ in range(n)]

    def option(self, read):
        tag = self.u8()
        if tag == 0:
            return None
        if tag == 1:
            return read()
        raise DecodeError(f"bad Option tag {tag}")

    def enum(self, names: list) -> str:
        index = self.u32()
        if index >= len(names):
            raise DecodeError(f"enum index {index} unknown (known: {names})")
        return names[index]


def decode_agent_state(payload: bytes) -> dict:
    """Decodes one AgentState payload (version byte + postcard body) into a dict."""
    if not payload:
        raise DecodeError("empty payload")
    if payload[0] != SCHEMA_VERSION:
        raise DecodeError(f"schema version {payload[0]}, this decoder speaks {SCHEMA_VERSION}")
    r = Reader(payload)
    r.pos = 1
    state = {
        "agent": r.u32(),
        "mission": r.u64(),
        "seq": r.u64(),
        "step": r.u64(),
        "time_s": r.f64(),
        "state": r.f64s(12),
        "accel_mps2": r.f64s(3),
        "yaw_rate_rad_s": r.f64(),
        "yaw_accel_rad_s2": r.f64(),
        "thrust_n": r.f64(),
        "torque_nm": r.f64s(3),
        "mode": r.enum(MODES),
        "health": {
            "decode_errors": r.u64(),
            "missed_deadlines": r.u64(),
            "leader_age_ms": r.option(r.u32),
            "rejected_payloads": r.u64(),
            "dropped_commands": r.u64(),
        },
        "role": r.enum(ROLES),
        "epoch": r.u64(),
        "formation_error_m": r.option(r.f64),
    }
    if r.pos != len(payload):
        raise DecodeError(f"{len(payload) - r.pos} bytes left after the message")
    return state


def position_m(state: dict) -> list:
    """p, the first three floats of the 12-float state."""
    return state["state"][0:3]


# The encoding of the worked example of WIRE.md section 6 (the same bytes as there).
GOLDEN_HEX = (
    # BEGIN golden hex (checked by wire/src/golden_tests.rs)
    "040701ac02e807000000000000f03f0000000000000040000000000000000000"
    "0000000000f83f000000000000e03f0000000000000000000000000000d03f00"
    "000000000000000000000000000000000000000000e0bf000000000000000000"
    "00000000000000000000000000c03f0000000000000000000000000000000000"
    "000000008023c0000000000000c03f0000000000000000000000000080134000"
    "0000000000000000000000000000000000000000000000020002011400000101"
    "01000000000000c03f"
    # END golden hex
)


def selftest() -> None:
    s = decode_agent_state(bytes.fromhex(GOLDEN_HEX))
    expected = {
        "agent": 7,
        "mission": 1,
        "seq": 300,
        "step": 1000,
        "time_s": 1.0,
        "state": [2.0, 0.0, 1.5, 0.5, 0.0, 0.25, 0.0, 0.0, -0.5, 0.0, 0.0, 0.125],
        "accel_mps2": [0.0, 0.0, -9.75],
        "yaw_rate_rad_s": 0.125,
        "yaw_accel_rad_s2": 0.0,
        "thrust_n": 4.875,
        "torque_nm": [0.0, 0.0, 0.0],
        "mode": "Flying",
        "health": {
            "decode_errors": 0,
            "missed_deadlines": 2,
            "leader_age_ms": 20,
            "rejected_payloads": 0,
            "dropped_commands": 0,
        },
        "role": "Follower",
        "epoch": 1,
        "formation_error_m": 0.125,
    }
    for field, want in expected.items():
        assert s[field] == want, f"{field}: got {s[field]!r}, want {want!r}"
    assert s.keys() == expected.keys()

    golden = bytes.fromhex(GOLDEN_HEX)
    bad_payloads = {
        "empty": b"",
        "wrong version": bytes([1]) + golden[1:],
        "truncated": golden[:-1],
        "trailing byte": golden + b"\x00",
        "bad mode": golden[:-18] + b"\x09" + golden[-17:],
    }
    for name, payload in bad_payloads.items():
        try:
            decode_agent_state(payload)
        except DecodeError:
            continue
        raise AssertionError(f"{name} payload decoded")
    print("selftest ok: WIRE.md example decodes to the documented AgentState")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("hex", nargs="?", help="one AgentState payload as hex")
    parser.add_argument("--selftest", action="store_true", help="check the WIRE.md test vector")
    args = parser.parse_args(argv)
    if args.selftest:
        selftest()
        return 0
    if args.hex is None:
        parser.error("give a payload as hex, or --selftest")
    try:
        print(json.dumps(decode_agent_state(bytes.fromhex(args.hex))))
    except (DecodeError, ValueError) as e:
        print(f"not an AgentState: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
