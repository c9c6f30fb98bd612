"""Two real rclpy processes talk through the schema codec and QoS (inside the netns).

Measured here (2-core VM, Fast DDS 2.14, rclpy 7.1.6 wheels, same for
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and SUBNET), seconds from Popen to:
interpreter + bootstrap re-exec ~0.04, imports (numpy, rclpy, wire) ~0.25, rclpy.init +
node ~0.35, first lockstep reply (both endpoints discovered) ~0.6; lockstep round trip
~0.8-1 ms. A late TRANSIENT_LOCAL subscriber gets the latest weights either ~0.4 s or
~3.4 s after its spawn (mostly the latter): the late sample then waits for the writer's
next heartbeat (Fast DDS default period 3 s). A Fast DDS profile with a 0.2 s
heartbeatPeriod made it ~0.4 s in 3 of 4 tries. Nodes must therefore not assume the
weights arrive "immediately" after start.
"""
from __future__ import annotations

import json
import re
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

NODES = Path(__file__).with_name("smoke_nodes.py")


def _timing(out: str) -> dict:
    m = re.search(r"^TIMING (.*)$", out, re.M)
    return json.loads(m.group(1)) if m else {}


def _spawn(ros_env, *args):
    return ros_env.spawn_script(NODES, args, env={"SMOKE_T0": repr(time.time())})


def test_lockstep_exchange_two_processes(ros_env, record_property):
    policy = _spawn(ros_env, "policy")
    sim = _spawn(ros_env, "sim", 30)
    ros_env.wait_output(sim, "SIM OK 30", timeout=60)
    assert sim.wait(10) == 0, ros_env.all_output()
    assert "DROP" not in ros_env.output(policy)
    t = _timing(ros_env.output(sim))
    record_property("ros_timing", t)
    print(f"\ndomain {ros_env.domain_id} sim timing: {t}")
    # speed is measured (printed, recorded), not asserted: the wait above bounds a hang
    assert t["first_reply"] > 0, t


def test_actor_weights_transient_local_late_joiner(ros_env, record_property):
    pub = _spawn(ros_env, "wpub")
    ros_env.wait_output(pub, "PUBLISHED 2 subscribers=0", timeout=30)  # nobody listening yet
    time.sleep(0.3)
    sub = _spawn(ros_env, "wsub")
    out = ros_env.wait_output(sub, "WSUB DONE", timeout=60)
    got = json.loads(re.search(r"^WSUB DONE (.*)$", out, re.M).group(1))
    assert got == [2], out  # depth 1: only the latest version, nothing older
    assert "bias0=2.0" in out and '"l0.weight": [32, 3]' in out
    assert pub.poll() is None, ros_env.all_output()  # publisher still alive, kept it for us
    t = _timing(out)
    record_property("ros_timing", t)
    print(f"\ndomain {ros_env.domain_id} late subscriber timing: {t}")


def test_fixture_gives_distinct_domains(ros_env):
    import rosnet

    other = rosnet.claim_domain_id()
    try:
        assert other.domain_id != ros_env.domain_id
        assert 1 <= other.domain_id <= 100
    finally:
        other.release()
    assert ros_env.env["ROS_DOMAIN_ID"] == str(ros_env.domain_id)
    assert rosnet.interfaces() == ["lo"]
