#!/usr/bin/env python3
"""Reads a recording with the independent PyPI `mcap` reader (through its summary and index)
and prints one JSON object: every channel (topic, schema, encodings, message count, whether
log and publish times never go backwards) and, per agent, what its raw states say
(seq, step, publish time, position, mode index, decoded here from the bytes following
WIRE.md) next to
what its decoded /tf transforms and telemetry say.

    python3 check_mcap.py FILE.mcap
"""
import json
import struct
import sys
from collections import defaultdict

from mcap.reader import make_reader


def varint(buf, i):
    """An unsigned LEB128 varint at buf[i:] (WIRE.md section 3): (value, next index)."""
    value, shift = 0, 0
    while True:
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        if b < 0x80:
            return value, i
        shift += 7


def agent_state_head(payload):
    """agent, seq, step, time_s and the position of an AgentState payload (WIRE.md section 5)."""
    i = 1  # byte 0 is the schema version
    agent, i = varint(payload, i)
    _mission, i = varint(payload, i)
    seq, i = varint(payload, i)
    step, i = varint(payload, i)
    time_s, x, y, z = struct.unpack_from("<4d", payload, i)
    # time, 12 states, 3 accelerations, yaw rate and acceleration, thrust, 3 torques.
    mode, _ = varint(payload, i + 22 * 8)
    return agent, seq, step, time_s, [x, y, z], mode


def main(path):
    channels = {}
    raw = defaultdict(list)
    tf = defaultdict(list)
    telemetry = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            c = channels.setdefault(channel.id, {
                "topic": channel.topic,
                "message_encoding": channel.message_encoding,
                "schema": schema.name if schema else None,
                "schema_encoding": schema.encoding if schema else None,
                "schema_bytes": len(schema.data) if schema else 0,
                "count": 0,
                "log_monotonic": True,
                "publish_monotonic": True,
                "last": (0, 0),
            })
            log, pub = message.log_time, message.publish_time
            c["log_monotonic"] &= log >= c["last"][0]
            c["publish_monotonic"] &= pub >= c["last"][1]
            c["last"] = (log, pub)
            c["count"] += 1
            topic = channel.topic
            if topic.endswith("/state") and topic.startswith("swarm/"):
                agent, seq, step, time_s, p, mode = agent_state_head(message.data)
                raw[agent].append([seq, step, pub, p, mode])
            elif topic == "/tf":
                for t in json.loads(message.data)["transforms"]:
                    agent = int(t["child_frame_id"].split("-")[1])
                    tr = t["translation"]
                    tf[agent].append([pub, [tr["x"], tr["y"], tr["z"]]])
            elif topic.startswith("/agent/") and topic.endswith("/telemetry"):
                m = json.loads(message.data)
                p = m["position_m"]
                telemetry[m["agent"]].append([pub, [p["x"], p["y"], p["z"]], m["thrust_n"]])
    for c in channels.values():
        del c["last"]
    out = {
        "statistics": {
            "message_count": summary.statistics.message_count,
            "channel_count": summary.statistics.channel_count,
            "chunk_count": summary.statistics.chunk_count,
        },
        "channels": sorted(channels.values(), key=lambda c: c["topic"]),
        "raw_states": raw,
        "tf": tf,
        "telemetry": telemetry,
    }
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
