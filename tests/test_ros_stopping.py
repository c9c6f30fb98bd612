"""Stop signals in a node process (``nodes/stopping.py``): DDS threads never take them, a
stuck node is ended after the grace, and a second signal changes nothing."""
from __future__ import annotations

import re
import signal
import time

import pytest

from rosnet import wait_until

pytestmark = pytest.mark.ros

# A node under run_node whose close() behaves as the test asks: "ok" returns at once,
# "stuck" never returns (as the policy node that hung in futex waits).
NODE = """
import os, sys, threading
import rclpy.node
from gtmbmf_ros.nodes import runtime, stopping
stopping.STOP_GRACE_S = float(sys.argv[2])

class Probe(rclpy.node.Node):
    def __init__(self):
        super().__init__("stop_probe")
        self.create_publisher(__import__("std_msgs.msg").msg.Float32, "probe", 1)
        print("READY", os.getpid(), flush=True)

    def close(self):
        print("CLOSE", flush=True)
        if sys.argv[1] == "stuck":
            threading.Event().wait()
        print("CLOSED", flush=True)

code = runtime.run_node(Probe, ["stop_probe"])
print("EXIT", code, flush=True)
sys.exit(code)
"""


def _blocked(pid: int, sig: int) -> dict[str, bool]:
    """Thread name -> whether ``sig`` is in its blocked mask, for every thread of ``pid``."""
    out = {}
    for status in __import__("pathlib").Path(f"/proc/{pid}/task").glob("*/status"):
        text = status.read_text()
        name = re.search(r"^Name:\s*(\S+)", text, re.M).group(1)
        mask = int(re.search(r"^SigBlk:\s*([0-9a-f]+)", text, re.M).group(1), 16)
        out[f"{name}/{status.parent.name}"] = bool(mask >> (sig - 1) & 1)
    return out


def _start(ros_env, how: str, grace: float = 30.0):
    p = ros_env.spawn_code(NODE, [how, grace], name=f"probe-{how}")
    ros_env.wait_output(p, "READY", 60)
    return p


def test_dds_threads_never_take_a_stop_signal(ros_env):
    p = _start(ros_env, "ok")
    masks = _blocked(p.pid, signal.SIGTERM)
    dds = {k: v for k, v in masks.items() if k.startswith("dds.")}
    assert dds, masks                     # Fast DDS runs its own threads in this process
    assert all(dds.values()), masks       # ... and every one of them blocks SIGTERM
    p.send_signal(signal.SIGTERM)
    assert p.wait(30) == 0, ros_env.all_output()
    assert "CLOSED" in ros_env.output(p)


def test_two_quick_signals_stop_it_once(ros_env):
    """Ctrl-C under a launcher arrives twice (the terminal's process group and the launcher)."""
    p = _start(ros_env, "ok")
    p.send_signal(signal.SIGINT)
    p.send_signal(signal.SIGINT)
    assert p.wait(30) == 0, ros_env.all_output()
    out = ros_env.output(p)
    assert out.count("CLOSE\n") == 1 and "CLOSED" in out and "EXIT 0" in out, out
    assert "Traceback" not in out, out


def test_a_node_stuck_in_close_is_ended_after_the_grace(ros_env):
    p = _start(ros_env, "stuck", grace=2.0)
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    ros_env.wait_output(p, "CLOSE", 30)
    assert p.wait(30) == 128 + signal.SIGTERM, ros_env.all_output()
    took = time.monotonic() - t0
    out = ros_env.output(p)
    assert "stop_probe: still running 2 s after SIGTERM; ending it now" in out, out
    assert "CLOSED" not in out and took >= 2.0, (took, out)


def test_a_stuck_node_ignores_later_signals_until_the_grace(ros_env):
    """More signals neither restart nor shorten the grace: the first one counts."""
    p = _start(ros_env, "stuck", grace=4.0)
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    ros_env.wait_output(p, "CLOSE", 30)
    wait_until(lambda: time.monotonic() - t0 > 1.0, 5)
    p.send_signal(signal.SIGINT)
    assert p.wait(30) == 128 + signal.SIGTERM, ros_env.all_output()
    assert time.monotonic() - t0 >= 4.0
    assert "after SIGTERM" in ros_env.output(p)


def test_a_stop_and_continue_is_not_a_stop_signal(ros_env):
    """SIGSTOP / SIGCONT (a debugger, a job-control suspend, the reliability tests' frozen
    policy) longer than the watcher's poll: the node goes on, and a SIGTERM still stops it."""
    p = _start(ros_env, "ok")
    p.send_signal(signal.SIGSTOP)
    time.sleep(1.5)
    p.send_signal(signal.SIGCONT)
    time.sleep(2.0)
    assert p.poll() is None and "CLOSE" not in ros_env.output(p), ros_env.all_output()
    p.send_signal(signal.SIGTERM)
    assert p.wait(30) == 0, ros_env.all_output()
    assert "CLOSED" in ros_env.output(p)
