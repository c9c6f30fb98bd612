"""Tiny rclpy processes for tests/test_ros_smoke.py:  python tests/smoke_nodes.py ROLE [N].

Roles: ``sim`` (lockstep: publish observation seq i, wait for command seq i, N times),
``policy`` (answer each observation with command seq, action=[sum(obs)]), ``wpub``
(publish actor_weights v1 then v2, then idle), ``wsub`` (print every actor_weights received).
Each prints ``TIMING {json}`` (seconds since the parent spawned it, env SMOKE_T0) and
uses only the schema codec and the schema QoS.
"""
import json
import os
import sys
import time

T0 = float(os.environ.get("SMOKE_T0", time.time()))
timing = {"exec": time.time() - T0}  # interpreter start incl. the wheel bootstrap re-exec

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import ExternalShutdownException  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from gtmbmf_ros.wire import WireError, load_schema, decode_weights, encode_weights  # noqa: E402

DIMS = {"obs_dim": 3, "act_dim": 1}
timing["import"] = time.time() - T0


def say(*a):
    print(*a, flush=True)


def main():
    role = sys.argv[1]
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 20
    rclpy.init()
    node = rclpy.create_node(f"smoke_{role}")
    timing["init"] = time.time() - T0
    obs_s, cmd_s, w_s = load_schema("observation"), load_schema("command"), load_schema("actor_weights")
    if role == "sim":
        pub = node.create_publisher(obs_s.msg_type(), obs_s.topic, obs_s.qos_profile())
        replies = {}
        node.create_subscription(cmd_s.msg_type(), cmd_s.topic,
                                 lambda m: replies.setdefault(cmd_s.decode(m, DIMS)["seq"], m),
                                 cmd_s.qos_profile())
        rtts = []
        for seq in range(n):
            obs = np.array([seq, 1.0, -0.5])
            msg = obs_s.encode(dict(seq=seq, episode=0, step=seq, obs=obs, eval=0), DIMS)
            t = time.time()
            last_pub = 0.0
            while seq not in replies:
                if time.time() - last_pub > 0.2:  # volatile: repeat until discovered
                    pub.publish(msg)
                    last_pub = time.time()
                rclpy.spin_once(node, timeout_sec=0.01)
                if time.time() - t > 20:
                    say("TIMEOUT waiting for command", seq)
                    return 3
            if seq == 0:
                timing["first_reply"] = time.time() - T0
            else:
                rtts.append(time.time() - t)
            d = cmd_s.decode(replies[seq], DIMS)
            assert abs(d["action"][0] - obs.sum()) < 1e-12, d
        timing["rtt_ms_median"] = 1e3 * float(np.median(rtts)) if rtts else None
        say("TIMING " + json.dumps(timing))
        say(f"SIM OK {n}")
    elif role == "policy":
        pub = node.create_publisher(cmd_s.msg_type(), cmd_s.topic, cmd_s.qos_profile())

        def on_obs(m):
            try:
                d = obs_s.decode(m, DIMS)
            except WireError as e:
                say("DROP", e.cause)
                return
            pub.publish(cmd_s.encode(dict(seq=d["seq"], action=[d["obs"].sum()]), DIMS))

        node.create_subscription(obs_s.msg_type(), obs_s.topic, on_obs, obs_s.qos_profile())
        say("TIMING " + json.dumps(timing))
        say("POLICY READY")
        rclpy.spin(node)
    elif role == "wpub":
        pub = node.create_publisher(w_s.msg_type(), w_s.topic, w_s.qos_profile())
        rng = np.random.default_rng(0)
        meta = {"obs_dim": 3, "act_dim": 1, "hidden": [32], "act_low": [-2.0], "act_high": [2.0]}
        for version in (1, 2):
            state = {"l0.weight": rng.normal(size=(32, 3)), "l0.bias": np.full(32, version),
                     "mu.weight": rng.normal(size=(1, 32)), "mu.bias": np.zeros(1)}
            pub.publish(encode_weights(state, version, meta))
        say(f"PUBLISHED 2 subscribers={pub.get_subscription_count()}")
        rclpy.spin(node)
    elif role == "wsub":
        got = []

        def on_w(m):
            v, meta, state = decode_weights(m, required_meta=("obs_dim", "act_dim", "hidden"))
            if not got:
                timing["first_weights"] = time.time() - T0
            got.append(v)
            say(f"GOT {v} bias0={state['l0.bias'][0]} shapes="
                + json.dumps({k: list(a.shape) for k, a in state.items()}))

        node.create_subscription(w_s.msg_type(), w_s.topic, on_w, w_s.qos_profile())
        t = time.time()
        while time.time() - t < 20:  # until 0.5 s after the first message (or 20 s)
            rclpy.spin_once(node, timeout_sec=0.05)
            if got and time.time() - T0 > timing["first_weights"] + 0.5:
                break
        say("TIMING " + json.dumps(timing))
        say("WSUB DONE " + json.dumps(got))
    else:
        raise SystemExit(f"unknown role {role}")
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (KeyboardInterrupt, ExternalShutdownException):
        sys.exit(0)
