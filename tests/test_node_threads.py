"""Threading in the nodes. FairRLock: a waiter is served after at most one more holding by a
thread that re-takes the lock in a tight loop (the learner's training thread); re-entrancy;
misuse is refused. ParamGate: the training thread mirroring H never swallows an outside
change arriving at the same time."""
from __future__ import annotations

import threading

import pytest

from gtmbmf_ros.nodes.fairlock import FairRLock


def holdings_before_served(lock, rounds: int = 5) -> list[int]:
    """A spinner re-takes ``lock`` back to back; another thread asks for it ``rounds`` times.
    Returns, per request, how many spinner holdings began after the request was made."""
    state = {"count": 0}
    stop = threading.Event()
    started = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            with lock:
                state["count"] += 1
                sum(range(3000))            # a short hold, like one update
                if state["count"] > 20:
                    started.set()

    t = threading.Thread(target=spin, daemon=True)
    t.start()
    assert started.wait(120), "the spinner never got going"
    waits = []
    for _ in range(rounds):
        mark = state["count"]
        with lock:
            waits.append(state["count"] - mark)
        sum(range(30000))
    stop.set()
    t.join(120)
    assert not t.is_alive(), "the spinner did not stop"
    return waits


def test_waiter_served_within_one_holding():
    waits = holdings_before_served(FairRLock())
    assert max(waits) <= 1, waits


def test_reentrant_and_release_by_owner_only():
    lock = FairRLock()
    with lock:
        with lock:
            pass
        errors = []

        def other() -> None:
            try:
                lock.release()
            except RuntimeError as exc:
                errors.append(str(exc))

        t = threading.Thread(target=other)
        t.start()
        t.join()
        assert errors and "does not hold" in errors[0]
    got = threading.Event()
    t = threading.Thread(target=lambda: (lock.acquire(), got.set(), lock.release()))
    t.start()
    assert got.wait(120), "the lock was not free after the nested exits"
    t.join(120)
    assert not t.is_alive()
    with pytest.raises(RuntimeError):
        lock.release()


class FakeNode:
    """Just enough of rclpy's Node for ParamGate: set_parameters runs the callbacks, and is
    held open until ``hold`` is set, so another thread's change arrives mid-mirror."""

    def __init__(self) -> None:
        self.hold = threading.Event()
        self.inside = threading.Event()
        self.held_open = None            # False: hold never came (the mirror went on alone)
        self.on_set = self.post_set = None

    def add_on_set_parameters_callback(self, cb):
        self.on_set = cb

    def add_post_set_parameters_callback(self, cb):
        self.post_set = cb

    def get_logger(self):
        import logging
        return logging.getLogger("fake")

    def set_parameters(self, params):
        result = self.on_set(params)
        self.inside.set()
        self.held_open = self.hold.wait(120)
        if result.successful:
            self.post_set(params)
        return [result]


def test_outside_change_during_a_mirror_is_still_validated_and_applied():
    from rclpy.parameter import Parameter

    from gtmbmf_ros.nodes.params import ParamGate

    node, applied = FakeNode(), []
    gate = ParamGate(node, {"tau": lambda v: None if 0 <= v <= 1 else "tau: out of range"},
                     lambda changes: None, applied.append)
    t = threading.Thread(target=gate.mirror, args=({"horizon": 3},))
    t.start()
    assert node.inside.wait(120)         # the training thread is mid-mirror
    bad = node.on_set([Parameter("tau", value=5.0)])
    good = [Parameter("tau", value=0.5)]
    ok = node.on_set(good)
    node.post_set(good)
    node.hold.set()
    t.join(120)
    assert not t.is_alive() and node.held_open, "the mirror did not wait for the change"
    assert not bad.successful and "out of range" in bad.reason
    assert ok.successful
    assert applied == [{"tau": 0.5}]     # the mirror itself applied nothing
