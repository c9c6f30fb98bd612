"""Helpers shared by the tests/test_reliability_*.py files (and bench/soak.py)."""
from __future__ import annotations

import array
import os
import signal
import subprocess
import threading
import time

import numpy as np

from gtmbmf_ros.wire import load_schema

DIMS = {"obs_dim": 3, "act_dim": 1}


class MatchedPublisher:
    """A test publisher that knows when a (new) subscriber has matched it.

    ``matched_total()`` is the publication-matched total_count: it grows by one for every
    subscription that ever matched, so a restarted node is seen even while DDS still lists
    the killed one (its participant lease has not run out yet).
    """

    def __init__(self, probe, schema: str, topic: str | None = None) -> None:
        from rclpy.event_handler import PublisherEventCallbacks

        s = load_schema(schema)
        self.schema = s
        self.total = 0
        self._lock = threading.Lock()

        def matched(info) -> None:
            with self._lock:
                self.total = max(self.total, int(info.total_count))
        self.pub = probe.node.create_publisher(
            s.msg_type(), topic or s.topic, s.qos_profile(),
            event_callbacks=PublisherEventCallbacks(matched=matched))

    def matched_total(self) -> int:
        with self._lock:
            return self.total

    def wait_new(self, before: int, timeout: float = 30.0) -> None:
        until(lambda: self.matched_total() > before, timeout,
              f"a new subscriber of {self.schema.topic}")

    def send(self, values: dict, dims: dict | None = DIMS) -> None:
        self.pub.publish(self.schema.encode(values, dims))


def TransitionLink(probe, topic: str | None = None) -> MatchedPublisher:
    return MatchedPublisher(probe, "transition", topic)


class Rows:
    """Seeded, pendulum-shaped, all-distinct training transitions."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)
        self.seq = 0
        self.episode = 0

    def episode_rows(self, steps: int) -> list[dict]:
        out = []
        for step in range(steps):
            th = self.rng.uniform(-np.pi, np.pi)
            obs = np.array([np.cos(th), np.sin(th), self.rng.uniform(-8, 8)])
            out.append({"seq": self.seq, "episode": self.episode, "step": step, "obs": obs,
                        "action": self.rng.uniform(-2, 2, 1), "reward": float(-th * th),
                        "next_obs": np.array([np.cos(th + 0.1), np.sin(th + 0.1),
                                              self.rng.uniform(-8, 8)]),
                        "terminated": 0, "truncated": int(step == steps - 1), "eval": 0})
            self.seq += 1
        self.episode += 1
        return out


def row_matrix(rows: list[dict]) -> np.ndarray:
    """Sent rows as the buffer stores them (float32): obs, action, reward, next_obs,
    terminated, truncated."""
    if not rows:
        return np.zeros((0, 10), np.float32)
    return np.stack([np.concatenate([r["obs"], r["action"], [r["reward"]], r["next_obs"],
                                     [r["terminated"], r["truncated"]]])
                     for r in rows]).astype(np.float32)


def buffer_matrix(ckpt: dict) -> np.ndarray:
    d = ckpt["agent"]["buffer"]["data"]
    return np.concatenate([d["obs"].numpy(), d["action"].numpy(),
                           d["reward"].numpy().reshape(-1, 1), d["next_obs"].numpy(),
                           d["terminated"].numpy().reshape(-1, 1),
                           d["truncated"].numpy().reshape(-1, 1)], 1)


def source_counts(ckpt: dict) -> dict:
    """Per source, the training budget a checkpoint holds (train_episodes, train_steps,
    ingested)."""
    return {ns: {k: v[k] for k in ("train_episodes", "train_steps", "ingested")}
            for ns, v in ckpt["session"]["sources"].items()}


def sigkill(p: subprocess.Popen) -> None:
    """SIGKILL the process group (a node is spawned in its own session) and reap it."""
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    p.wait(10)


def rss_kb(pid: int) -> int | None:
    """VmRSS of a live process in kB (None once it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def latest(probe, key: str, pred, timeout: float, what: str):
    """The newest recorded message under ``key`` satisfying ``pred`` (waits for one)."""
    return probe.wait_for(lambda: next((m for m in reversed(probe.messages(key)) if pred(m)),
                                       None), timeout, what)


def clear(probe, *keys: str) -> None:
    with probe.lock:
        for k in keys:
            probe.got.pop(k, None)


def until(pred, timeout: float, what: str, interval: float = 0.01):
    end = time.monotonic() + timeout
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() > end:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(interval)


# ----------------------------------------------------------------------------- fuzzing
def _copy(msg):
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label=d.label, size=d.size, stride=d.stride)
                    for d in msg.layout.dim]
    m.layout.data_offset = msg.layout.data_offset
    m.data = array.array("d", msg.data)
    return m


def _mutations(good, schema, dims, rng):
    """(kind, message) variants of one valid Float64MultiArray message."""
    from std_msgs.msg import MultiArrayDimension

    n = len(good.data)
    segs = schema.offsets(dims)
    out = []

    def variant(kind, edit):
        m = _copy(good)
        edit(m)
        out.append((kind, m))

    i = int(rng.integers(len(good.layout.dim)))
    variant("label", lambda m: setattr(m.layout.dim[i], "label", "x" + m.layout.dim[i].label))
    variant("long_label", lambda m: setattr(m.layout.dim[i], "label", "y" * 10_000))
    variant("dim_size", lambda m: setattr(m.layout.dim[i], "size",
                                          m.layout.dim[i].size + int(rng.integers(1, 5))))
    variant("stride", lambda m: setattr(m.layout.dim[i], "stride", m.layout.dim[i].stride + 1))
    variant("offset", lambda m: setattr(m.layout, "data_offset", int(rng.integers(1, 9))))
    variant("dim_missing", lambda m: m.layout.dim.pop(i))
    variant("dim_extra", lambda m: m.layout.dim.append(
        MultiArrayDimension(label="extra", size=0, stride=0)))
    variant("data_short", lambda m: setattr(m, "data", array.array("d", m.data[:-1])))
    variant("data_long", lambda m: setattr(m, "data", array.array("d", list(m.data) + [0.0])))
    variant("empty", lambda m: (setattr(m, "data", array.array("d")),
                                setattr(m.layout, "dim", [])))
    variant("no_layout", lambda m: setattr(m.layout, "dim", []))
    variant("huge_data", lambda m: setattr(m, "data", array.array("d", bytes(8 * 1_000_000))))

    def huge_claim(m):   # a layout that claims a huge first segment, data to match
        big = 250_000
        sizes = [d.size for d in m.layout.dim]
        sizes[-1] += big
        rem = sum(sizes)
        for d, s in zip(m.layout.dim, sizes):
            d.size, d.stride, rem = s, rem, rem - s
        m.data = array.array("d", list(m.data) + [0.0] * big)
    variant("huge_layout", huge_claim)
    for seg in schema.segments:
        sl = segs[seg.label]
        k = sl.start + int(rng.integers(max(sl.stop - sl.start, 1)))
        if seg.finite or seg.integer or seg.one_of is not None:
            for bad in (float("nan"), float("inf"), float("-inf")):
                def put(m, k=k, bad=bad):
                    m.data[k] = bad
                variant(f"{seg.label}={bad}", put)
        if seg.integer:
            variant(f"{seg.label}=frac", lambda m, k=k: m.data.__setitem__(k, 1.5))
        if seg.min is not None:
            variant(f"{seg.label}<min", lambda m, k=k, v=seg.min: m.data.__setitem__(k, v - 1))
        if seg.max is not None:
            variant(f"{seg.label}>max", lambda m, k=k, v=seg.max: m.data.__setitem__(k, v * 4))
        if seg.one_of is not None:
            for v in (0.5, 2.0, -1.0):
                variant(f"{seg.label}={v}", lambda m, k=k, v=v: m.data.__setitem__(k, v))
    assert n == len(good.data)
    return out


def invalid_messages(schema_name: str, values: dict, dims=DIMS, seed: int = 0,
                     rounds: int = 3, allow_plain: bool = False):
    """Seeded invalid variants of a valid message, each checked to be refused by the codec
    (the contract). Returns [(kind, message)]; kinds the codec accepts are left out."""
    from gtmbmf_ros.wire import WireError

    s = load_schema(schema_name)
    rng = np.random.default_rng(seed)
    good = s.encode(values, dims)
    out = []
    for _ in range(rounds):
        for kind, m in _mutations(good, s, dims, rng):
            try:
                s.decode(m, dims, allow_plain=allow_plain)
            except WireError:
                out.append((kind, m))
    return out
