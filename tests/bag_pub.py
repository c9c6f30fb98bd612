"""Synthetic sim for tests/test_bags.py:  python tests/bag_pub.py MODE

Publishes tests/bag_synth.py's 4 short episodes (an eval block of 2, then 2 training) (schema-encoded, schema QoS, real rclpy
publishers) once the recorder's subscriptions are matched: observation, command, /clock,
transition, reward, joint_states, episode, plus actor_weights (latched) and learner_status
once at the start. MODE ``all``: everything, then ``PUB DONE``; ``half``: every episode but
the last and the first 2 steps of the last, then ``PUB HALF`` (and keeps running).
Prints ``HASHES {topic: RIHS01}`` from the live graph (get_publishers_info_by_topic).
"""
import json
import os
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bag_synth as S  # noqa: E402
from gtmbmf_ros.wire import encode_status, encode_weights, load_schema  # noqa: E402


def say(*a):
    print(*a, flush=True)


def main():
    mode = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node("bag_pub")
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    keys = ("observation", "command", "transition", "reward", "joint_states", "episode",
            "actor_weights", "learner_status", "clock")
    schemas = {k: load_schema(k) for k in keys}
    pubs = {k: node.create_publisher(s.msg_type(), s.topic, s.qos_profile())
            for k, s in schemas.items()}
    t0 = time.time()
    while not all(p.get_subscription_count() >= 1 for p in pubs.values()):
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.time() - t0 > 40:
            say("TIMEOUT waiting for the recorder",
                {k: p.get_subscription_count() for k, p in pubs.items()})
            return 3
    time.sleep(0.5)      # let the recorder's side of the match settle too
    hashes = {}
    for k, p in pubs.items():
        for i in node.get_publishers_info_by_topic(p.topic_name):
            if i.node_name == "bag_pub":
                hashes[p.topic_name] = str(i.topic_type_hash)
    say("HASHES " + json.dumps(hashes))

    meta = {"obs_dim": 3, "act_dim": 1, "hidden": [4], "act_low": [-2.0], "act_high": [2.0]}
    state = {"l0.weight": np.ones((4, 3)), "l0.bias": np.zeros(4), "mu.weight": np.ones((1, 4)),
             "mu.bias": np.zeros(1)}
    pubs["actor_weights"].publish(encode_weights(state, 1, meta))
    pubs["learner_status"].publish(encode_status({"stage": "warmup"}, "/learner"))

    def stamp(t):
        sec = int(t)
        return Time(sec=sec, nanosec=int(round((t - sec) * 1e9)))

    eps = S.episodes()
    evs = S.events(eps)
    n_steps = 0
    for key, v in evs:
        if mode == "half" and key == "command" and v["seq"] >= sum(
                len(e["reward"]) for e in eps[:-1]) + 2:
            break
        if key == "clock":
            msg = Clock(clock=stamp(v["t"]))
        elif key == "joint_states":
            msg = JointState(name=["hinge"], position=v["position"], velocity=v["velocity"])
            msg.header.stamp = stamp(v["t"])
        else:
            msg = schemas[key].encode(v, S.DIMS)
        pubs[key].publish(msg)
        if key == "transition":
            n_steps += 1
            time.sleep(0.004)
        if key == "episode":
            time.sleep(0.05)
    if mode == "half":
        say(f"PUB HALF {n_steps}")
        while True:
            rclpy.spin_once(node, timeout_sec=0.2)
    time.sleep(0.5)
    say(f"PUB DONE {n_steps}")
    t = time.time()
    while time.time() - t < 30:         # stay (keeps the graph) until the test ends
        rclpy.spin_once(node, timeout_sec=0.2)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (KeyboardInterrupt, ExternalShutdownException):
        sys.exit(0)
