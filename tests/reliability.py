"""Helpers shared by the tests/test_reliability_*.py files (and bench/soak.py)."""
from __future__ import annotations

import array
import dataclasses
import math
import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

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
    """The newest recorded message under ``key`` satisfying ``pred`` (waits for one; on a
    timeout the error shows the newest message under ``key``)."""
    return probe.wait_for(lambda: next((m for m in reversed(probe.messages(key)) if pred(m)),
                                       None), timeout, what,
                          seen=lambda: (probe.messages(key) or ["nothing"])[-1])


def clear(probe, *keys: str) -> int:
    """Forget ``keys``' messages, and any still in flight from before now (Probe.forget)."""
    return probe.forget(*keys)


def until(pred, timeout: float, what: str, interval: float = 0.01, seen=None):
    """Poll ``pred`` until it returns something truthy (returned). After ``timeout`` s a
    TimeoutError says what was awaited and, with ``seen`` (a callable), what was seen."""
    end = time.monotonic() + timeout
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() > end:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}"
                               + (f"; seen: {seen()}" if seen is not None else ""))
        time.sleep(interval)


# ----------------------------------------------------------------------------- fuzzing
# What is invalid is decided HERE, from msg_schemas/<name>.yaml (read with yaml, not through
# gtmbmf_ros.wire) and the layout convention of msg_schemas/README.md. Each variant names the
# rule it breaks and the WireError causes the README's cause table gives for that rule. The
# codec under test is asked only afterwards: a variant it accepts, or refuses for a cause the
# contract does not give, fails whoever asked for the set (invalid_messages raises).
CONTRACT_DIR = Path(__file__).resolve().parents[1] / "msg_schemas"
LAYOUT, SIZE = frozenset({"layout"}), frozenset({"size"})


@dataclass(frozen=True)
class Invalid:
    kind: str                   # what was changed, e.g. "stride", "obs=nan"
    why: str                    # the contract rule it breaks
    causes: frozenset           # WireError causes the README gives for breaking that rule
    msg: object                 # the Float64MultiArray
    cause: str = ""             # the cause the codec refused it with (set by invalid_messages)


def contract(name: str) -> dict:
    return yaml.safe_load((CONTRACT_DIR / f"{name}.yaml").read_text())


def contract_segments(raw: dict, dims: dict | None) -> list[tuple[str, int, dict]]:
    """(label, size, validation) per segment, sizes resolved from ``dims``."""
    out = []
    for seg in raw["segments"]:
        size = seg["size"]
        n = int((dims or {})[size]) if isinstance(size, str) else int(size)
        out.append((str(seg["label"]), n, dict(seg.get("validation") or {})))
    return out


def contract_message(raw: dict, values: dict, dims: dict | None):
    """The valid message, built by hand from the contract: one layout dim per segment in
    schema order, size = segment length, stride = length from that dim on, data_offset 0."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    segs = contract_segments(raw, dims)
    data: list[float] = []
    for label, n, _ in segs:
        v = np.asarray(values[label], np.float64).reshape(-1)
        assert v.size == n, f"test values: {label} has {v.size} values, the contract {n}"
        data += v.tolist()
    m = Float64MultiArray()
    rem = len(data)
    for label, n, _ in segs:
        m.layout.dim.append(MultiArrayDimension(label=label, size=n, stride=rem))
        rem -= n
    m.layout.data_offset = 0
    m.data = array.array("d", data)
    return m


def _copy(msg):
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label=d.label, size=d.size, stride=d.stride)
                    for d in msg.layout.dim]
    m.layout.data_offset = msg.layout.data_offset
    m.data = array.array("d", msg.data)
    return m


def _resize(m, i: int, extra: int) -> None:
    """Segment i claims ``extra`` more values, with strides and data to match: the layout
    stays self-consistent, only the size the schema fixes for segment i is broken."""
    sizes = [d.size for d in m.layout.dim]
    sizes[i] += extra
    rem = sum(sizes)
    for d, s in zip(m.layout.dim, sizes):
        d.size, d.stride, rem = s, rem, rem - s
    start = sum(sizes[:i])
    data = list(m.data)
    m.data = array.array("d", data[:start] + [0.0] * extra + data[start:])


def contract_mutations(raw: dict, good, dims: dict | None, rng,
                       allow_plain: bool = False) -> list[Invalid]:
    """Invalid variants of the valid message ``good`` (see contract_message)."""
    from std_msgs.msg import MultiArrayDimension

    segs = contract_segments(raw, dims)
    starts = np.cumsum([0] + [n for _, n, _ in segs])
    total = int(starts[-1])
    plain = raw.get("plain_fallback") if allow_plain else None
    if plain:   # no dims = a plain command (only the fallback segment's values): a wrong count
        assert total != dict((lab, n) for lab, n, _ in segs)[plain]
    no_dims = SIZE if plain else LAYOUT
    out: list[Invalid] = []

    def variant(kind, why, causes, edit):
        m = _copy(good)
        edit(m)
        out.append(Invalid(kind, why, frozenset(causes), m))

    i = int(rng.integers(len(segs)))
    lab, n_i = segs[i][0], segs[i][1]
    j = next(k for k in range(i + 1, i + len(segs)) if segs[k % len(segs)][0] != lab) \
        % len(segs)
    dim = lambda m: m.layout.dim[i]    # noqa: E731
    variant("label", f"dim[{i}].label must be {lab!r}", LAYOUT,
            lambda m: setattr(dim(m), "label", "x" + lab))
    variant("long_label", f"dim[{i}].label must be {lab!r}", LAYOUT,
            lambda m: setattr(dim(m), "label", "y" * 10_000))

    def swap(m):
        a, b = m.layout.dim[i], m.layout.dim[j]
        a.label, b.label = b.label, a.label
    variant("label_order", "dims in schema order", LAYOUT, swap)
    variant("dim_size", f"segment {lab!r} has size {n_i}", SIZE,
            lambda m: _resize(m, i, int(rng.integers(1, 5))))
    variant("huge_layout", f"segment {lab!r} has size {n_i}", SIZE,
            lambda m: _resize(m, i, 250_000))
    # the size alone: breaks both the segment size and the stride rule
    variant("dim_size_only", f"segment {lab!r} has size {n_i}; strides", SIZE | LAYOUT,
            lambda m: setattr(dim(m), "size", n_i + int(rng.integers(1, 5))))
    variant("stride", f"dim[{i}].stride is the length from dim {i} on", LAYOUT,
            lambda m: setattr(dim(m), "stride", dim(m).stride + 1))
    variant("offset", "layout.data_offset is 0", LAYOUT,
            lambda m: setattr(m.layout, "data_offset", int(rng.integers(1, 9))))
    variant("dim_missing", f"one dim per segment ({len(segs)})", LAYOUT,
            lambda m: m.layout.dim.pop(i))
    variant("dim_extra", f"one dim per segment ({len(segs)})", LAYOUT,
            lambda m: m.layout.dim.append(MultiArrayDimension(label="extra", size=0, stride=0)))
    variant("data_short", f"len(data) is the sum of the segment sizes ({total})", SIZE,
            lambda m: setattr(m, "data", array.array("d", m.data[:-1])))
    variant("data_long", f"len(data) is the sum of the segment sizes ({total})", SIZE,
            lambda m: setattr(m, "data", array.array("d", list(m.data) + [0.0])))
    variant("huge_data", f"len(data) is the sum of the segment sizes ({total})", SIZE,
            lambda m: setattr(m, "data", array.array("d", bytes(8 * 1_000_000))))
    variant("empty", f"one dim per segment ({len(segs)})" + (f"; a plain command has "
            f"len({plain}) values" if plain else ""), no_dims,
            lambda m: (setattr(m, "data", array.array("d")), setattr(m.layout, "dim", [])))
    variant("no_layout", f"one dim per segment ({len(segs)})" + (f"; a plain command has "
            f"len({plain}) values" if plain else ""), no_dims,
            lambda m: setattr(m.layout, "dim", []))

    for (label, n, v), st in zip(segs, starts):
        if not v or n == 0:
            continue
        k = int(st) + int(rng.integers(n))
        integer, one_of = bool(v.get("integer")), v.get("one_of")
        lo, hi = v.get("min"), v.get("max")

        def put(kind, why, causes, x, k=k):
            variant(kind, why, causes, lambda m: m.data.__setitem__(k, x))

        def causes_for(x, base):
            """``base``, plus `integer` where x is also not integral in an integer segment."""
            return base | ({"integer"} if integer and not float(x).is_integer() else set())
        if v.get("finite") or integer:
            for bad in (math.nan, math.inf, -math.inf):
                put(f"{label}={bad}", f"{label}: finite", {"nonfinite"}, bad)
        elif one_of is not None:    # NaN/Inf is not one of the values (the codec: nonfinite)
            for bad in (math.nan, math.inf, -math.inf):
                put(f"{label}={bad}", f"{label}: one of {one_of}", {"range", "nonfinite"}, bad)
        if integer:
            x = (lo if lo is not None else 0.0) + 0.5
            if hi is None or x <= hi:
                put(f"{label}=frac", f"{label}: integer", {"integer"}, x)
        if lo is not None:
            x = float(lo) - 1.0
            put(f"{label}<min", f"{label} >= {lo}", causes_for(x, {"range"}), x)
        if hi is not None:
            x = float(hi) + max(1.0, abs(float(hi)))
            put(f"{label}>max", f"{label} <= {hi}", causes_for(x, {"range"}), x)
        if one_of is not None:
            for x in (0.5, -1.0, max(one_of) + 1.0):
                if x not in one_of:
                    put(f"{label}={x}", f"{label}: one of {one_of}", causes_for(x, {"range"}), x)
    return out


def invalid_messages(schema_name: str, values: dict, dims=DIMS, seed: int = 0,
                     rounds: int = 3, allow_plain: bool = False, codec=None) -> list[Invalid]:
    """Seeded invalid variants of the valid message ``values`` (contract_mutations), each
    put to ``codec`` (default: the wire codec, ``load_schema(schema_name)``). The valid one
    must decode to ``values``; every variant must be refused with a cause its rule gives
    (recorded in ``.cause``). AssertionError listing every disagreement otherwise."""
    from gtmbmf_ros.wire import WireError

    raw = contract(schema_name)
    codec = codec or load_schema(schema_name)
    good = contract_message(raw, values, dims)
    decoded = codec.decode(good, dims, allow_plain=allow_plain)
    for label, _, _ in contract_segments(raw, dims):
        assert np.array_equal(np.asarray(decoded[label], np.float64).reshape(-1),
                              np.asarray(values[label], np.float64).reshape(-1)), label
    rng = np.random.default_rng(seed)
    out, wrong = [], []
    for _ in range(rounds):
        for inv in contract_mutations(raw, good, dims, rng, allow_plain):
            try:
                codec.decode(inv.msg, dims, allow_plain=allow_plain)
            except WireError as exc:
                if exc.cause in inv.causes:
                    out.append(dataclasses.replace(inv, cause=exc.cause))
                else:
                    wrong.append(f"{inv.kind}: refused as {exc.cause!r}, the contract gives "
                                 f"{sorted(inv.causes)} ({inv.why})")
                continue
            wrong.append(f"{inv.kind}: ACCEPTED, but the contract says {inv.why}")
    assert not wrong, (f"the codec disagrees with msg_schemas/{schema_name}.yaml:\n  "
                       + "\n  ".join(wrong))
    return out
