#!/usr/bin/env python3
"""Read a tpgp rollout MCAP with the independent Python `mcap` reader; print a JSON summary.

    python3 tests/interop/read_rollout.py ROLLOUT.mcap
"""

import json
import sys

from mcap.reader import make_reader


def main():
    topics = {}
    poses = []
    path = []
    frames = {}
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            t = topics.setdefault(
                channel.topic,
                {"schema": schema.name, "schema_encoding": schema.encoding, "encoding": channel.message_encoding, "count": 0},
            )
            t["count"] += 1
            json.loads(schema.data)  # the jsonschema must be valid JSON
            msg = json.loads(message.data)
            if channel.topic == "/rollout/pose":
                p = msg["pose"]["position"]
                poses.append([p["x"], p["y"], p["z"]])
                assert message.log_time == msg["timestamp"]["sec"] * 10**9 + msg["timestamp"]["nsec"]
            elif channel.topic == "/rollout/path":
                path = [[q["position"]["x"], q["position"]["y"], q["position"]["z"]] for q in msg["poses"]]
            elif channel.topic == "/tf":
                for tf in msg["transforms"]:
                    tr = tf["translation"]
                    frames[tf["child_frame_id"]] = [tr["x"], tr["y"], tr["z"]]
    print(
        json.dumps(
            {
                "topics": topics,
                "poses": poses,
                "path": path,
                "frames": frames,
                "statistics_messages": summary.statistics.message_count if summary and summary.statistics else None,
            }
        )
    )


if __name__ == "__main__":
    main()
