"""Writing episode bags (rosbag2, MCAP storage) with ``rosbags``; no rclpy.

* :class:`EpisodeBag`: one rosbag2 folder, raw CDR in, crash-aware (marker file while
  open, chunks flushed + fsynced periodically, metadata.yaml written + fsynced at close).
* :class:`RunRecorder`: splits a live message stream into one bag per episode. The recorder
  node feeds it ``(topic, cdr_bytes, source_ns, received_ns)``; tests can feed it directly.
* :func:`recover`: rebuild an interrupted bag (no metadata.yaml) from its summary-less .mcap.

Episode routing (see docs/bags.md):
  * an episode is identified by ``seq - step`` of its observations / transitions (the seq
    of its step-0 observation); the sim's ``episode`` field is the training episode number
    or the eval *block* number, so it is not unique. ``command`` follows its observation
    by ``seq``; an ``episode`` summary goes to the latest episode with its (index, eval).
  * every other topic (reward, joint_states, /clock, actor_weights, ...) is routed by the
    *publisher's* source timestamp: it belongs to the latest episode whose first
    observation/transition was published at or before it. A message is routed once an
    observation/transition published after it has been taken (DDS delivers each writer's
    samples in order, so every earlier episode start is then known), or after
    ``route_delay_s`` at the latest.
  * an episode's bag is closed ``close_grace_s`` after the first sign of its end (its
    terminal transition, its ``episode`` summary, or a later episode starting) once no
    queued message can still belong to it.

Log time (the bag timestamp) = sim time of the latest ``/clock`` published at or before
the message (``stamp="auto"`` once any /clock was seen; messages older than the first
/clock get the first clock value), else the receive time (system clock, ns).
"""
from __future__ import annotations

import bisect
import os
import shutil
import time
from collections import Counter, deque
from pathlib import Path
from typing import Callable, Iterable, Mapping

import numpy as np

from . import CUSTOM_PREFIX, MARKER, METADATA, RUN_FILE, TopicSpec, episode_dir_name, typestore

F64MA = "std_msgs/msg/Float64MultiArray"
INFINITE = (9223372036, 854775807)     # RMW_DURATION_INFINITE as rosbag2 writes it


# ----------------------------------------------------------------------------- QoS
def qos_from_dict(q: Mapping) -> "object":
    """msg_schemas QoS dict -> rosbags Qos (what a publisher with that QoS offers)."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    inf = QosTime(*INFINITE)
    return Qos(history=QosHistory[str(q.get("history", "keep_last")).upper()],
               depth=int(q.get("depth", 10)),
               reliability=QosReliability[str(q.get("reliability", "reliable")).upper()],
               durability=QosDurability[str(q.get("durability", "volatile")).upper()],
               deadline=inf, lifespan=inf, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=inf, avoid_ros_namespace_conventions=False)


def qos_from_rclpy(p) -> "object":
    """rclpy QoSProfile (e.g. from get_publishers_info_by_topic) -> rosbags Qos."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def dur(d):
        ns = int(getattr(d, "nanoseconds", 0) or 0)
        if ns <= 0 or ns >= 2 ** 63 - 1 or ns // 10 ** 9 >= INFINITE[0]:
            return QosTime(*INFINITE) if ns != 0 else QosTime(0, 0)
        return QosTime(ns // 10 ** 9, ns % 10 ** 9)

    def enum(cls, v, default):
        try:
            return cls(int(v))
        except (ValueError, TypeError):
            return default

    return Qos(history=enum(QosHistory, p.history, QosHistory.UNKNOWN),
               depth=int(p.depth),
               reliability=enum(QosReliability, p.reliability, QosReliability.UNKNOWN),
               durability=enum(QosDurability, p.durability, QosDurability.UNKNOWN),
               deadline=dur(p.deadline), lifespan=dur(p.lifespan),
               liveliness=enum(QosLiveliness, p.liveliness, QosLiveliness.UNKNOWN),
               liveliness_lease_duration=dur(p.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(p.avoid_ros_namespace_conventions))


# ----------------------------------------------------------------------------- fsync
def fsync_path(path: Path) -> None:
    """fsync a file or a directory (best effort on platforms without dir fsync)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# ----------------------------------------------------------------------------- one bag
class EpisodeBag:
    """One rosbag2 MCAP folder. ``topics``: resolved topic name -> (type, [rosbags Qos]).

    While open the folder holds the .mcap and ``INCOMPLETE_RECORDING.txt`` but no
    metadata.yaml; :meth:`close` writes metadata.yaml (via rosbags), fsyncs the .mcap, the
    metadata and the folder, then removes the marker. ``flush()`` closes the pending MCAP
    chunk and fsyncs, so a SIGKILL loses at most one flush period of messages
    (recoverable with :func:`recover`).
    """

    def __init__(self, path: Path, topics: Mapping[str, tuple[str, list]], fsync: bool = True):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        self.fsync = fsync
        self.writer = Writer(self.path, version=Writer.VERSION_LATEST,
                             storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        (self.path / MARKER).write_text(
            f"This bag was being recorded by pid {os.getpid()} (started "
            f"{time.strftime('%Y-%m-%d %H:%M:%S')}).\nIf that recorder is gone, the recording "
            f"was interrupted: there is no metadata.yaml.\nRebuild what was flushed with:\n"
            f"  gtmbmf-bag recover {self.path}\n")
        ts = typestore()
        self.conns = {}
        for topic, (typ, qos) in topics.items():
            self.conns[topic] = self.writer.add_connection(
                topic, typ, typestore=ts, serialization_format="cdr",
                offered_qos_profiles=list(qos))
        self.counts: Counter = Counter()
        self.closed = False

    @property
    def mcap_path(self) -> Path:
        return self.path / f"{self.path.name}.mcap"

    def write(self, topic: str, log_ns: int, raw: bytes) -> None:
        self.writer.write(self.conns[topic], int(log_ns), raw)
        self.counts[topic] += 1

    def flush(self, background: Callable | None = None) -> None:
        """Close the pending chunk (if it holds messages), flush and fsync the .mcap.
        ``background(fn)``: run the fsync there (it is safe alongside further writes)."""
        st = self.writer.storage
        chunk = getattr(st, "chunk", None)
        if chunk is None or not chunk.msgs:
            return
        st.close_chunk()
        st.bio.flush()
        if self.fsync:
            fd = st.bio.fileno()

            def sync():
                try:
                    os.fsync(fd)
                except OSError:
                    pass        # closed meanwhile: close() fsyncs anyway
            (background or (lambda f: f()))(sync)

    def close(self, custom: Mapping[str, object] | None = None) -> None:
        if self.closed:
            return
        if self.writer.storage is not None:      # idempotent if interrupted after this
            for k, v in (custom or {}).items():
                self.writer.set_custom_data(CUSTOM_PREFIX + k, str(v))
            self.writer.close()
        if self.fsync:
            fsync_path(self.mcap_path)
            fsync_path(self.path / METADATA)
        try:
            (self.path / MARKER).unlink()
        except FileNotFoundError:
            pass
        if self.fsync:
            fsync_path(self.path)
            fsync_path(self.path.parent)
        self.closed = True


# ----------------------------------------------------------------------------- routing
def parse_f64ma(raw: bytes) -> tuple[list[tuple[str, int]], np.ndarray]:
    """CDR Float64MultiArray -> ([(label, size)], data). Raises on malformed bytes."""
    m = typestore().deserialize_cdr(raw, F64MA)
    return [(d.label, int(d.size)) for d in m.layout.dim], np.asarray(m.data, np.float64)


def _fields(dims: list[tuple[str, int]], data: np.ndarray, want: Iterable[str]) -> dict:
    out, pos = {}, 0
    for label, size in dims:
        if label in want and size == 1 and pos < data.size:
            out[label] = float(data[pos])
        pos += size
    return out


class _Slot:
    """Book-keeping for one episode of the run. ``key`` = (generation, start_seq) where
    start_seq = seq - step of its observations/transitions (the seq of its step-0
    observation: unique per sim process, as the sim's ``seq`` is never reset)."""

    __slots__ = ("key", "index", "eval", "bag", "pending", "start_src", "end_wall", "terminal",
                 "summary", "steps", "step_set", "ret", "late", "closed", "dims", "first_log")

    def __init__(self, key: tuple[int, int], index: int, eval_flag: bool | None):
        self.key = key
        self.index = index                # the sim's `episode` field (eval: block number)
        self.eval = eval_flag
        self.bag: EpisodeBag | None = None
        self.pending: list = []           # (topic, log_ns, raw) before the bag can be named
        self.start_src: int | None = None
        self.end_wall: int | None = None  # monotonic ns of the first end evidence
        self.terminal: dict | None = None
        self.summary: dict | None = None
        self.steps = 0
        self.step_set: set = set()
        self.ret = 0.0
        self.late: Counter = Counter()
        self.closed = False
        self.dims: dict = {}
        self.first_log: int | None = None


class RunRecorder:
    """Split a stream of raw messages into one bag per episode under ``run_dir``.

    ``topics``: resolved topic name -> :class:`TopicSpec`. ``offered_qos(topic)`` returns
    the publishers' offered QoS (rosbags Qos list) at bag-open time, or [] (then the
    schema QoS is recorded). ``now_ns``: monotonic clock (injectable for tests).

    Episode identity: the sim's ``episode`` field is the training episode number, or the
    eval *block* number for evaluation episodes (several eval episodes share it), so it is
    not unique. An episode is identified by ``seq - step`` (the seq of its first
    observation); the folder name uses the sim's index: ``ep<index>_train`` or
    ``eval<block>_<k>`` (k-th episode of that eval block).
    """

    def __init__(self, run_dir: str | Path, topics: Mapping[str, TopicSpec], *,
                 run_id: str = "", close_grace_s: float = 0.5, route_delay_s: float = 1.0,
                 flush_period_s: float = 1.0, stamp: str = "auto", repeat_latched: bool = False,
                 fsync: bool = True, offered_qos: Callable[[str], list] | None = None,
                 log: Callable[[str], object] = print,
                 now_ns: Callable[[], int] = time.monotonic_ns, background: bool = False):
        if stamp not in ("auto", "receive"):
            raise ValueError(f"stamp must be 'auto' or 'receive', got {stamp!r}")
        # background=True: bag closes (MCAP summary, metadata, 4 fsyncs) and flush fsyncs
        # run on one worker thread, so the caller (the node's executor) keeps taking
        # messages: a stalled recorder makes keep_last-10 publishers drop samples for it.
        self._worker = None
        if background:
            from concurrent.futures import ThreadPoolExecutor

            self._worker = ThreadPoolExecutor(1, thread_name_prefix="bag-io")
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.run_id = run_id or self.run_dir.name
        self.topics = dict(topics)
        self.close_grace = int(close_grace_s * 1e9)
        self.route_delay = int(route_delay_s * 1e9)
        self.flush_period = int(flush_period_s * 1e9)
        self.stamp = stamp
        self.repeat_latched = repeat_latched
        self.fsync = fsync
        self.offered_qos = offered_qos or (lambda topic: [])
        self.log = log
        self.now = now_ns
        self.gen = 0                          # +1 when the sim restarts (seq starts over)
        self.watermark = -1                   # max source time of observation/transition taken
        self.clock_watermark = -1             # max source time of /clock taken
        self._first_wall: int | None = None   # arrival of the first message
        self._last_labeled_wall = 0           # arrival of the latest observation/transition
        self.slots: dict[tuple, _Slot] = {}   # every episode seen (closed ones are small)
        self.open: dict[tuple, _Slot] = {}    # not closed yet
        self.keys: list[tuple] = []           # sorted slot keys (gen, start_seq)
        self.starts: list[tuple] = []         # sorted (start_src, key)
        self._pre: list = []                  # routed before any episode started
        self.queue: deque = deque()           # (recv_wall, topic, raw, src, recv, key|None)
        self.clock_src: list[int] = []        # sorted source timestamps of /clock messages
        self.clock_val: list[int] = []
        self.latched: dict[str, tuple[int, bytes]] = {}
        self.counts: Counter = Counter()      # received per topic
        self.unparsable: Counter = Counter()
        self.dropped: Counter = Counter()     # could not be placed in any bag
        self.closed_dirs: list[Path] = []
        self._last_flush = self.now()
        self._warned: set = set()
        self._write_run_file()

    # -- inputs ------------------------------------------------------------------
    def _role(self, topic: str) -> str | None:
        spec = self.topics.get(topic)
        return spec.schema if spec is not None else None

    def on_message(self, topic: str, raw: bytes, src_ns: int = 0, recv_ns: int = 0) -> None:
        """One received message (CDR bytes as published; written unchanged)."""
        wall = self.now()
        recv_ns = int(recv_ns) or time.time_ns()
        src_ns = int(src_ns) or recv_ns
        raw = bytes(raw)
        self.counts[topic] += 1
        role = self._role(topic)
        key = None
        if role == "clock":
            self._on_clock(raw, src_ns)
        elif role in ("observation", "transition"):
            key = self._label(topic, role, raw, src_ns, wall)
            if key is not None:
                self._last_labeled_wall = wall
                if src_ns > self.watermark:
                    self.watermark = src_ns
        spec = self.topics.get(topic)
        if spec is not None and spec.latched:
            self.latched[topic] = (src_ns, raw)
        if self._first_wall is None:
            self._first_wall = wall
        self.queue.append((wall, topic, raw, src_ns, recv_ns, key))
        if len(self.queue) > 10_000:      # never grow without bound
            self.poll(wall, force=True)

    def _on_clock(self, raw: bytes, src_ns: int) -> None:
        try:
            m = typestore().deserialize_cdr(raw, "rosgraph_msgs/msg/Clock")
        except Exception:
            self.unparsable["/clock"] += 1
            return
        val = int(m.clock.sec) * 1_000_000_000 + int(m.clock.nanosec)
        self.clock_watermark = max(self.clock_watermark, src_ns)
        i = bisect.bisect_right(self.clock_src, src_ns)
        self.clock_src.insert(i, src_ns)
        self.clock_val.insert(i, val)
        if len(self.clock_src) > 200_000:  # keep memory bounded on very long runs
            del self.clock_src[:100_000], self.clock_val[:100_000]

    def _label(self, topic, role, raw, src_ns, wall) -> tuple | None:
        try:
            dims, data = parse_f64ma(raw)
        except Exception:
            self.unparsable[topic] += 1
            return None
        f = _fields(dims, data, ("seq", "episode", "step", "reward", "terminated", "truncated",
                                 "eval", "return", "length"))
        ev = bool(f["eval"]) if "eval" in f else None
        if "episode" not in f or not np.isfinite(f["episode"]) or f["episode"] < 0:
            self.unparsable[topic] += 1
            return None
        idx = int(f["episode"])
        if not all(k in f and np.isfinite(f[k]) for k in ("seq", "step")):
            self.unparsable[topic] += 1
            return None
        start = int(f["seq"]) - int(f["step"])
        key = (self.gen, start)
        old = self.slots.get(key)
        if old is not None and old.closed and role == "observation" and f["step"] == 0:
            self.gen += 1                 # a step-0 observation of a closed episode: new sim
            self.log(f"recorder: seq {start} seen again at step 0: sim restarted "
                     f"(generation {self.gen})")
            key = (self.gen, start)
        slot = self.slots.get(key)
        if slot is None:
            slot = self.slots[key] = self.open[key] = _Slot(key, idx, ev)
            bisect.insort(self.keys, key)
            for other in self.open.values():       # a later episode started: earlier ones end
                if other.key < key:
                    self._end_evidence(other, wall)
        if slot.closed:
            return key
        if slot.start_src is None or src_ns < slot.start_src:
            if slot.start_src is not None:
                self.starts.remove((slot.start_src, key))
            slot.start_src = src_ns
            bisect.insort(self.starts, (src_ns, key))
        if slot.eval is None:
            slot.eval = ev
        if role == "transition":
            slot.steps += 1
            slot.step_set.add(int(f["step"]))
            slot.ret += f.get("reward", 0.0)
            if not slot.dims:
                sizes = dict(dims)
                slot.dims = {"obs_dim": sizes.get("obs"), "act_dim": sizes.get("action")}
            if f.get("terminated") or f.get("truncated"):
                slot.terminal = f
                self._end_evidence(slot, wall)
        return key

    def _end_evidence(self, slot: _Slot, wall: int) -> None:
        if slot.end_wall is None:
            slot.end_wall = wall

    # -- routing / writing ----------------------------------------------------------
    def _log_time(self, src_ns: int, recv_ns: int, topic: str, raw: bytes) -> int:
        if self.stamp == "receive" or not self.clock_val:
            return recv_ns
        if self._role(topic) == "clock":
            try:
                m = typestore().deserialize_cdr(raw, "rosgraph_msgs/msg/Clock")
                return int(m.clock.sec) * 1_000_000_000 + int(m.clock.nanosec)
            except Exception:
                pass
        i = bisect.bisect_right(self.clock_src, src_ns) - 1
        return self.clock_val[max(i, 0)]

    def _by_seq(self, seq: int) -> tuple | None:
        i = bisect.bisect_right(self.keys, (self.gen, seq)) - 1
        if i >= 0 and self.keys[i][0] == self.gen:
            return self.keys[i]
        return None

    def _summary_slot(self, raw: bytes, src_ns: int) -> tuple | None:
        """An `episode` summary (no seq) belongs to the latest episode with its (index, eval)
        that started (source time) before it; sets that slot's summary."""
        try:
            dims, data = parse_f64ma(raw)
        except Exception:
            return None
        f = _fields(dims, data, ("episode", "return", "length", "eval", "terminated",
                                 "truncated"))
        if "episode" not in f:
            return None
        idx, ev = f["episode"], (bool(f["eval"]) if "eval" in f else None)
        best = None
        for s in self.slots.values():
            if (s.index == idx and s.start_src is not None and s.start_src <= src_ns
                    and (ev is None or s.eval is None or s.eval == ev)
                    and (best is None or s.start_src > best.start_src)):
                best = s
        if best is None:
            return None
        if not best.closed and best.summary is None:
            best.summary = f
            if best.eval is None:
                best.eval = ev
            self._end_evidence(best, self.now())
        return best.key

    def _target(self, topic: str, raw: bytes, src_ns: int, key: tuple | None) -> _Slot | None:
        if key is None and self._role(topic) == "episode":
            key = self._summary_slot(raw, src_ns)
        if key is None and self._role(topic) == "command":
            # a command answers the observation with its seq: same episode
            try:
                dims, data = parse_f64ma(raw)
                seq = _fields(dims, data, ("seq",)).get("seq")
                key = None if seq is None or not np.isfinite(seq) else self._by_seq(int(seq))
            except Exception:
                key = None
        if key is not None:
            return self.slots[key]
        i = bisect.bisect_right(self.starts, (src_ns, (2 ** 62, 2 ** 62))) - 1
        return self.slots[self.starts[i][1]] if i >= 0 else None

    def _route(self, item) -> None:
        _, topic, raw, src, recv, key = item
        slot = self._target(topic, raw, src, key)
        log_ns = self._log_time(src, recv, topic, raw)
        if slot is None:
            # before the first episode: keep it for the first bag (e.g. actor_weights)
            self._pre.append((topic, log_ns, raw))
            return
        if slot.closed:
            later = [s for s in self.open.values() if s.key > slot.key]
            if not later:
                self.dropped[topic] += 1
                self._warn(f"late:{topic}", f"{topic}: message for closed episode "
                                            f"{self._name(slot)} arrived too late; dropped")
                return
            slot = min(later, key=lambda s: s.key)
            slot.late[topic] += 1
        self._write(slot, topic, log_ns, raw)

    def _write(self, slot: _Slot, topic: str, log_ns: int, raw: bytes) -> None:
        if slot.first_log is None or log_ns < slot.first_log:
            slot.first_log = log_ns
        if slot.bag is None:
            slot.pending.append((topic, log_ns, raw))
            if slot.eval is not None:
                self._open(slot)
            return
        slot.bag.write(topic, log_ns, raw)

    def _ordinal(self, slot: _Slot) -> int:
        return sum(1 for s in self.slots.values() if s.key[0] == slot.key[0]
                   and s.index == slot.index and s.eval == slot.eval and s.key < slot.key)

    def _name(self, slot: _Slot) -> str:
        return episode_dir_name(slot.index, slot.eval, self._ordinal(slot))

    def _open(self, slot: _Slot) -> None:
        name = self._name(slot)
        path = self.run_dir / name
        k = 0
        while path.exists():
            k += 1
            path = self.run_dir / f"{name}_{k}"
        if k:
            self.log(f"recorder: {name} exists in {self.run_dir}; writing {path.name}")
        specs = {}
        for topic, spec in self.topics.items():
            try:
                offered = list(self.offered_qos(topic) or [])
            except Exception:
                offered = []
            specs[topic] = (spec.type, offered or [qos_from_dict(spec.qos)])
        slot.bag = EpisodeBag(path, specs, fsync=self.fsync)
        pending, slot.pending = slot.pending, []
        first = min([t for _, t, _ in pending] + ([slot.first_log] if slot.first_log else []),
                    default=0)
        written_latched = {t for t, _, _ in pending if self.topics[t].latched}
        pre, self._pre = self._pre, []
        for topic, log_ns, raw in pre:   # e.g. actor_weights published before episode 0
            slot.bag.write(topic, min(log_ns, first) if first else log_ns, raw)
            if self.topics[topic].latched:
                written_latched.add(topic)
        if self.repeat_latched:
            for topic, (src, raw) in self.latched.items():
                if topic not in written_latched and src <= (slot.start_src or src):
                    slot.bag.write(topic, first, raw)
                    slot.late["repeated/" + topic] += 1
        for topic, log_ns, raw in pending:
            slot.bag.write(topic, log_ns, raw)

    def poll(self, wall: int | None = None, force: bool = False) -> None:
        """Route ready messages, close finished episodes, flush periodically (a timer calls
        it, e.g. every 50 ms)."""
        wall = self.now() if wall is None else wall
        # A message is routed once an observation/transition AND a /clock published after
        # it were taken (per-writer FIFO: every earlier episode start and the clock value
        # for its log time are then known). Without any /clock (after route_delay from the
        # first message) only the observation/transition watermark counts. When the stream
        # has been quiet for route_delay (end of run, paused sim), everything aged goes.
        if self.queue:
            if self.clock_val:
                ready = min(self.watermark, self.clock_watermark)
            elif self._first_wall is not None and wall - self._first_wall >= self.route_delay:
                ready = self.watermark
            else:
                ready = -1
            quiet = wall - self._last_labeled_wall >= self.route_delay
            keep = deque()
            for item in self.queue:
                if item[3] <= ready or force or (quiet and wall - item[0] >= self.route_delay):
                    self._route(item)
                else:
                    keep.append(item)
            self.queue = keep
        pending_src = min((q[3] for q in self.queue), default=None)
        for slot in sorted(self.open.values(), key=lambda s: s.key):
            if slot.end_wall is None or wall - slot.end_wall < self.close_grace:
                continue
            if slot.summary is None and wall - slot.end_wall < max(5 * self.close_grace,
                                                                   self.route_delay + 5e9):
                continue                # its `episode` summary may still be queued
            if pending_src is not None:
                nxt = [s.start_src for s in self.slots.values()
                       if s.key > slot.key and s.start_src is not None]
                if not nxt or pending_src < min(nxt):
                    continue            # a queued message may still belong to it
            self._close_slot(slot, "finished")
        if wall - self._last_flush >= self.flush_period:
            self._last_flush = wall
            for slot in self.open.values():
                if slot.bag is not None:
                    slot.bag.flush(self._bg)

    def _custom(self, slot: _Slot, reason: str) -> dict:
        summ = slot.summary or {}
        length = int(summ["length"]) if "length" in summ else None
        contiguous = slot.step_set == set(range(slot.steps))
        complete = (slot.summary is not None and length == slot.steps and contiguous
                    and reason == "finished")
        term = slot.terminal or {}
        c = {"run_id": self.run_id, "episode": slot.index,
             "eval": "unknown" if slot.eval is None else int(slot.eval),
             "eval_ordinal": self._ordinal(slot) if slot.eval else "",
             "start_seq": slot.key[1], "generation": slot.key[0],
             "steps": slot.steps,
             "return": repr(float(summ["return"])) if "return" in summ else "",
             "length": "" if length is None else length,
             "terminated": int(bool(summ.get("terminated", term.get("terminated", 0)))),
             "truncated": int(bool(summ.get("truncated", term.get("truncated", 0)))),
             "complete": "true" if complete else "false",
             "closed_by": reason,
             "stamp": "receive" if (self.stamp == "receive" or not self.clock_val) else "sim",
             "obs_dim": slot.dims.get("obs_dim") or "", "act_dim": slot.dims.get("act_dim") or ""}
        if slot.late:
            c["late"] = ",".join(f"{k}:{v}" for k, v in sorted(slot.late.items()))
        return c

    def _close_slot(self, slot: _Slot, reason: str) -> None:
        if slot.closed:
            return
        if slot.bag is None and slot.pending:
            self._open(slot)            # eval flag never seen: ep..._unknown
        if slot.bag is not None:
            custom = self._custom(slot, reason)
            bag, steps = slot.bag, slot.steps

            def close():
                bag.close(custom)
                self.log(f"recorder: closed {bag.path.name} ({steps} transitions, "
                         f"complete={custom['complete']})")
            self._bg(close)
            self.closed_dirs.append(bag.path)
            slot.bag = None
        slot.closed = True
        slot.pending = []
        slot.step_set = set()
        self.open.pop(slot.key, None)

    def _bg(self, fn: Callable[[], object]) -> None:
        if self._worker is None:
            fn()
            return
        fut = self._worker.submit(fn)
        fut.add_done_callback(lambda f: f.exception() and self.log(
            f"recorder: background bag I/O failed: {f.exception()!r}"))

    def close(self) -> None:
        """Clean shutdown: route everything, close all bags (unfinished ones are marked
        complete=false / closed_by=shutdown); waits for background I/O."""
        while self.queue:
            self._route(self.queue.popleft())
        for slot in sorted(self.open.values(), key=lambda s: s.key):
            fin = slot.summary is not None or slot.terminal is not None
            self._close_slot(slot, "finished" if fin else "shutdown")
        if self._worker is not None:
            self._worker.shutdown(wait=True)
            self._worker = None
        if self._pre:
            self.log(f"recorder: {len(self._pre)} messages before the first episode were "
                     f"not written (no episode bag was opened)")
            self._pre = []

    def _warn(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.log("recorder: " + text + " [logged once]")

    def _write_run_file(self) -> None:
        import yaml

        p = self.run_dir / RUN_FILE
        if p.exists():
            return
        info = {"run_id": self.run_id, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "split": "episode", "storage": "mcap",
                "topics": {n: s.type for n, s in self.topics.items()},
                "layout": "one rosbag2 folder per episode: epNNNNNN_{train,eval}/",
                "stamp": self.stamp}
        tmp = p.with_suffix(".tmp")
        tmp.write_text(yaml.safe_dump(info, sort_keys=False))
        tmp.replace(p)


# ----------------------------------------------------------------------------- direct writing
def write_bag(path: str | Path, topics: Mapping[str, str],
              messages: Iterable[tuple[str, int, bytes]],
              custom: Mapping[str, object] | None = None,
              qos: Mapping[str, Mapping] | None = None) -> Path:
    """Write a bag directly: ``topics`` name -> type, ``messages`` (topic, log_ns, cdr).
    Used by tests and tools (e.g. to write a bag with a malformed row)."""
    specs = {t: (typ, [qos_from_dict((qos or {}).get(t, {}))]) for t, typ in topics.items()}
    bag = EpisodeBag(Path(path), specs, fsync=False)
    for topic, ns, raw in messages:
        bag.write(topic, ns, raw)
    bag.close(custom)
    return bag.path


def serialize(obj, msgtype: str) -> bytes:
    """rosbags message object -> CDR bytes (little endian, as rmw publishes)."""
    return bytes(typestore().serialize_cdr(obj, msgtype))


def f64ma_cdr(labels_sizes: list[tuple[str, int]], data, strides: list[int] | None = None,
              data_offset: int = 0) -> bytes:
    """Build a Float64MultiArray CDR payload without rclpy (schema layout convention
    unless ``strides`` is given)."""
    ts = typestore()
    Dim = ts.types["std_msgs/msg/MultiArrayDimension"]
    Layout = ts.types["std_msgs/msg/MultiArrayLayout"]
    Msg = ts.types[F64MA]
    data = np.asarray(data, np.float64).reshape(-1)
    if strides is None:
        total = sum(n for _, n in labels_sizes)
        strides, rem = [], total
        for _, n in labels_sizes:
            strides.append(rem)
            rem -= n
    dims = [Dim(label=lab, size=int(n), stride=int(s))
            for (lab, n), s in zip(labels_sizes, strides)]
    return serialize(Msg(layout=Layout(dim=dims, data_offset=data_offset), data=data), F64MA)


# ----------------------------------------------------------------------------- recovery
def recover(bag_dir: str | Path, log: Callable[[str], object] = print) -> Path:
    """Rebuild an interrupted bag (a folder with a .mcap but no metadata.yaml).

    Reads the .mcap as a stream (no summary / index needed), keeps every complete record
    (messages in chunks that were flushed before the crash), writes a new bag with the same
    name and metadata (custom_data complete=false, recovered=true), and replaces the
    folder. Returns the folder. Raises ValueError if there is nothing to recover.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    bag_dir = Path(bag_dir)
    if (bag_dir / METADATA).exists():
        raise ValueError(f"{bag_dir} has a metadata.yaml: it is complete, nothing to recover")
    mcaps = sorted(bag_dir.glob("*.mcap"))
    if not mcaps:
        raise ValueError(f"{bag_dir}: no .mcap file")
    schemas, channels, msgs = {}, {}, []
    truncated = False
    with open(mcaps[0], "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    msgs.append((rec.channel_id, rec.log_time, bytes(rec.data)))
        except (McapError, EOFError, ValueError, Exception) as e:  # truncated tail
            truncated = True
            log(f"recover: {mcaps[0].name}: stream ends early ({type(e).__name__}); "
                f"keeping the {len(msgs)} complete messages before it")
    if not channels:
        raise ValueError(f"{bag_dir}: no complete channel records in {mcaps[0].name} "
                         f"(killed before the first flush); nothing to recover")
    from . import parse_dir_name

    topics = {}
    for ch in channels.values():
        topics[ch.topic] = schemas[ch.schema_id].name if ch.schema_id in schemas else None
    topics = {t: typ for t, typ in topics.items() if typ}
    tmp_root = bag_dir.parent / f".recover-{bag_dir.name}"
    if tmp_root.exists():
        shutil.rmtree(tmp_root)
    tmp_root.mkdir()
    new = tmp_root / bag_dir.name
    custom = {"complete": "false", "recovered": "true", "closed_by": "recovered",
              "stream_truncated": str(truncated).lower()}
    index, ev, ordinal = parse_dir_name(bag_dir.name)
    if index is not None:
        custom["episode"] = index
        custom["eval"] = "unknown" if ev is None else int(ev)
        if ordinal is not None:
            custom["eval_ordinal"] = ordinal
    counts = Counter()
    steps, starts = set(), set()
    by_ch = {cid: ch.topic for cid, ch in channels.items()}
    for cid, _, raw in msgs:
        t = by_ch.get(cid)
        counts[t] += 1
        if t is not None and t.rsplit("/", 1)[-1] == "transition":
            try:
                dims, data = parse_f64ma(raw)
                f = _fields(dims, data, ("step", "seq"))
                if "step" in f:
                    steps.add(int(f["step"]))
                    if "seq" in f:
                        starts.add(int(f["seq"]) - int(f["step"]))
            except Exception:
                pass
    custom["steps"] = len(steps)
    if starts:
        custom["start_seq"] = min(starts)
    write_bag(new, topics, ((by_ch[c], ns, raw) for c, ns, raw in msgs if by_ch.get(c) in topics),
              custom=custom)
    old = tmp_root / (bag_dir.name + ".orig")
    bag_dir.rename(old)
    new.rename(bag_dir)
    shutil.rmtree(tmp_root)
    fsync_path(bag_dir.parent)
    log(f"recover: {bag_dir}: {len(msgs)} messages on {len(topics)} topics, "
        f"{len(steps)} transitions (marked complete=false, recovered=true)")
    return bag_dir
