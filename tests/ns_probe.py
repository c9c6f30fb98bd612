"""Run inside a (simulated) host: record the transitions published on some topics, dump them
to JSON when a stop file appears. Used by test_ros_hosts.py, which runs it with
``ip netns exec NS``, so it sees exactly what the sim of that host published.

    python tests/ns_probe.py OUT.json STOPFILE /env0/transition [...]
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from probe import Probe  # noqa: E402

DIMS = {"obs_dim": 3, "act_dim": 1}


def plain(value):
    return value.tolist() if hasattr(value, "tolist") else value


def main() -> int:
    out, stop, topics = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3:]
    # named "recorder": the host's sim (wait_for_recorder) starts only once we subscribed
    probe = Probe(int(os.environ["ROS_DOMAIN_ID"]), name="recorder")
    for t in topics:
        probe.listen("transition", DIMS, topic=t)
        probe.hold_sim(t.rsplit("/", 1)[0])
    print(f"PROBE READY {topics}", flush=True)
    try:
        while not stop.exists():
            time.sleep(0.1)
        data = {t: [{k: plain(v) for k, v in m.items()} for m in probe.messages(t)]
                for t in topics}
    finally:
        probe.close()
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(data))   # floats round-trip exactly through json (repr)
    tmp.replace(out)
    print(f"PROBE DONE {[len(v) for v in data.values()]}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
