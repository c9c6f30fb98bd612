"""Splitting a live message stream into one bag per episode (no rclpy).

The recorder node feeds :class:`RunRecorder` ``(topic, cdr_bytes, source_ns, received_ns)``;
tests feed it directly. Routing rules (docs/bags.md, "Episode boundaries"):

* an episode is identified by ``seq - step`` of its observations / transitions (the seq of
  its step-0 observation); the sim's ``episode`` field is the training episode number or
  the eval *block* number, so it is not unique. ``command`` follows its observation by
  ``seq``; an ``episode`` summary goes to the latest episode with its (index, eval).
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
import time
from collections import Counter, deque
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from . import RUN_FILE, TopicSpec, episode_dir_name, typestore
from .bagfile import EpisodeBag, check_flush_support
from .f64ma import parse_f64ma, scalar_fields
from .records import EpisodeKey, EpisodeSlot, EpisodeStart, Latched, Received, Stamped

QUEUE_BOUND = 10_000            # queued messages before a forced routing pass
_LAST = EpisodeKey(2 ** 62, 2 ** 62)   # sorts after every real key (bisect sentinel)


def _clock_ns(raw: bytes) -> int:
    m = typestore().deserialize_cdr(raw, "rosgraph_msgs/msg/Clock")
    return int(m.clock.sec) * 1_000_000_000 + int(m.clock.nanosec)


class SimClock:
    """The /clock values seen, by their publisher time: sim time at a given source time."""

    MAX = 200_000               # keep memory bounded on very long runs (drop the oldest half)

    def __init__(self):
        self.src: list[int] = []         # sorted source timestamps of /clock messages
        self.val: list[int] = []         # their sim time, ns
        self.watermark = -1              # max source time of a /clock taken

    def __bool__(self) -> bool:
        return bool(self.val)

    def add(self, src_ns: int, val_ns: int) -> None:
        self.watermark = max(self.watermark, src_ns)
        i = bisect.bisect_right(self.src, src_ns)
        self.src.insert(i, src_ns)
        self.val.insert(i, val_ns)
        if len(self.src) > self.MAX:
            del self.src[:self.MAX // 2], self.val[:self.MAX // 2]

    def at(self, src_ns: int) -> int:
        """The latest clock published at or before ``src_ns`` (else the first one)."""
        i = bisect.bisect_right(self.src, src_ns) - 1
        return self.val[max(i, 0)]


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

    Raises ``bagfile.FlushUnsupported`` at construction if the installed rosbags cannot
    flush an open bag (the crash guarantee would not hold).
    """

    def __init__(self, run_dir: str | Path, topics: Mapping[str, TopicSpec], *,
                 run_id: str = "", close_grace_s: float = 0.5, route_delay_s: float = 1.0,
                 flush_period_s: float = 1.0, stamp: str = "auto", repeat_latched: bool = False,
                 fsync: bool = True, offered_qos: Callable[[str], list] | None = None,
                 log: Callable[[str], object] = print,
                 now_ns: Callable[[], int] = time.monotonic_ns, background: bool = False):
        if stamp not in ("auto", "receive"):
            raise ValueError(f"stamp must be 'auto' or 'receive', got {stamp!r}")
        check_flush_support()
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
        self.clock = SimClock()
        self._first_wall: int | None = None   # arrival of the first message
        self._last_labeled_wall = 0           # arrival of the latest observation/transition
        self.slots: dict[EpisodeKey, EpisodeSlot] = {}   # every episode seen
        self.open: dict[EpisodeKey, EpisodeSlot] = {}    # not closed yet
        self.keys: list[EpisodeKey] = []      # sorted
        self.starts: list[EpisodeStart] = []  # sorted
        self._pre: list[Stamped] = []         # routed before any episode started
        self.queue: deque[Received] = deque()
        self.latched: dict[str, Latched] = {}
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
            self.latched[topic] = Latched(src_ns, raw)
        if self._first_wall is None:
            self._first_wall = wall
        self.queue.append(Received(wall, topic, raw, src_ns, recv_ns, key))
        if len(self.queue) > QUEUE_BOUND:     # never grow without bound
            self.poll(wall, force=True)

    def _on_clock(self, raw: bytes, src_ns: int) -> None:
        try:
            val = _clock_ns(raw)
        except Exception:
            self.unparsable["/clock"] += 1
            return
        self.clock.add(src_ns, val)

    def _label(self, topic: str, role: str, raw: bytes, src_ns: int,
               wall: int) -> EpisodeKey | None:
        """The episode an observation/transition names (opening its slot if new)."""
        try:
            dims, data = parse_f64ma(raw)
        except Exception:
            self.unparsable[topic] += 1
            return None
        f = scalar_fields(dims, data, ("seq", "episode", "step", "reward", "terminated",
                                       "truncated", "eval", "return", "length"))
        ev = bool(f["eval"]) if "eval" in f else None
        if "episode" not in f or not np.isfinite(f["episode"]) or f["episode"] < 0:
            self.unparsable[topic] += 1
            return None
        idx = int(f["episode"])
        if not all(k in f and np.isfinite(f[k]) for k in ("seq", "step")):
            self.unparsable[topic] += 1
            return None
        start = int(f["seq"]) - int(f["step"])
        key = EpisodeKey(self.gen, start)
        old = self.slots.get(key)
        if old is not None and old.closed and role == "observation" and f["step"] == 0:
            self.gen += 1                 # a step-0 observation of a closed episode: new sim
            self.log(f"recorder: seq {start} seen again at step 0: sim restarted "
                     f"(generation {self.gen})")
            key = EpisodeKey(self.gen, start)
        slot = self.slots.get(key)
        if slot is None:
            slot = self.slots[key] = self.open[key] = EpisodeSlot(key, idx, ev)
            bisect.insort(self.keys, key)
            for other in self.open.values():       # a later episode started: earlier ones end
                if other.key < key:
                    self._end_evidence(other, wall)
        if slot.closed:
            return key
        if slot.start_src is None or src_ns < slot.start_src:
            if slot.start_src is not None:
                self.starts.remove(EpisodeStart(slot.start_src, key))
            slot.start_src = src_ns
            bisect.insort(self.starts, EpisodeStart(src_ns, key))
        if slot.eval is None:
            slot.eval = ev
        if role == "transition":
            slot.steps += 1
            slot.step_set.add(int(f["step"]))
            if not slot.dims:
                sizes = dict(dims)
                slot.dims = {"obs_dim": sizes.get("obs"), "act_dim": sizes.get("action")}
            if f.get("terminated") or f.get("truncated"):
                slot.terminal = f
                self._end_evidence(slot, wall)
        return key

    @staticmethod
    def _end_evidence(slot: EpisodeSlot, wall: int) -> None:
        if slot.end_wall is None:
            slot.end_wall = wall

    # -- routing / writing ----------------------------------------------------------
    def _log_time(self, msg: Received) -> int:
        if self.stamp == "receive" or not self.clock:
            return msg.recv_ns
        if self._role(msg.topic) == "clock":
            try:
                return _clock_ns(msg.raw)
            except Exception:
                pass
        return self.clock.at(msg.src_ns)

    def _by_seq(self, seq: int) -> EpisodeKey | None:
        i = bisect.bisect_right(self.keys, (self.gen, seq)) - 1
        if i >= 0 and self.keys[i].generation == self.gen:
            return self.keys[i]
        return None

    def _summary_slot(self, raw: bytes, src_ns: int) -> EpisodeKey | None:
        """An `episode` summary (no seq) belongs to the latest episode with its (index, eval)
        that started (source time) before it; sets that slot's summary."""
        try:
            dims, data = parse_f64ma(raw)
        except Exception:
            return None
        f = scalar_fields(dims, data, ("episode", "return", "length", "eval", "terminated",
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

    def _target(self, msg: Received) -> EpisodeSlot | None:
        key = msg.key
        if key is None and self._role(msg.topic) == "episode":
            key = self._summary_slot(msg.raw, msg.src_ns)
        if key is None and self._role(msg.topic) == "command":
            # a command answers the observation with its seq: same episode
            try:
                dims, data = parse_f64ma(msg.raw)
                seq = scalar_fields(dims, data, ("seq",)).get("seq")
                key = None if seq is None or not np.isfinite(seq) else self._by_seq(int(seq))
            except Exception:
                key = None
        if key is not None:
            return self.slots[key]
        i = bisect.bisect_right(self.starts, (msg.src_ns, _LAST)) - 1
        return self.slots[self.starts[i].key] if i >= 0 else None

    def _route(self, msg: Received) -> None:
        slot = self._target(msg)
        log_ns = self._log_time(msg)
        if slot is None:
            # before the first episode: keep it for the first bag (e.g. actor_weights)
            self._pre.append(Stamped(msg.topic, log_ns, msg.raw))
            return
        if slot.closed:
            later = [s for s in self.open.values() if s.key > slot.key]
            if not later:
                self.dropped[msg.topic] += 1
                self._warn(f"late:{msg.topic}", f"{msg.topic}: message for closed episode "
                                                f"{self._name(slot)} arrived too late; dropped")
                return
            slot = min(later, key=lambda s: s.key)
            slot.late[msg.topic] += 1
        self._write(slot, msg.topic, log_ns, msg.raw)

    def _write(self, slot: EpisodeSlot, topic: str, log_ns: int, raw: bytes) -> None:
        if slot.first_log is None or log_ns < slot.first_log:
            slot.first_log = log_ns
        if slot.bag is None:
            slot.pending.append(Stamped(topic, log_ns, raw))
            if slot.eval is not None:
                self._open(slot)
            return
        slot.bag.write(topic, log_ns, raw)

    def _ordinal(self, slot: EpisodeSlot) -> int:
        return sum(1 for s in self.slots.values() if s.key.generation == slot.key.generation
                   and s.index == slot.index and s.eval == slot.eval and s.key < slot.key)

    def _name(self, slot: EpisodeSlot) -> str:
        return episode_dir_name(slot.index, slot.eval, self._ordinal(slot))

    def _open(self, slot: EpisodeSlot) -> None:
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
            specs[topic] = (spec.type, offered or [spec.qos.to_rosbags()])
        bag = slot.bag = EpisodeBag(path, specs, fsync=self.fsync)
        pending, slot.pending = slot.pending, []
        first = min([m.log_ns for m in pending] + ([slot.first_log] if slot.first_log else []),
                    default=0)
        written_latched = {m.topic for m in pending if self.topics[m.topic].latched}
        pre, self._pre = self._pre, []
        for m in pre:                    # e.g. actor_weights published before episode 0
            bag.write(m.topic, min(m.log_ns, first) if first else m.log_ns, m.raw)
            if self.topics[m.topic].latched:
                written_latched.add(m.topic)
        if self.repeat_latched:
            for topic, latest in self.latched.items():
                if topic not in written_latched and latest.src_ns <= (slot.start_src
                                                                      or latest.src_ns):
                    bag.write(topic, first, latest.raw)
                    slot.late["repeated/" + topic] += 1
        for m in pending:
            bag.write(m.topic, m.log_ns, m.raw)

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
            if self.clock:
                ready = min(self.watermark, self.clock.watermark)
            elif self._first_wall is not None and wall - self._first_wall >= self.route_delay:
                ready = self.watermark
            else:
                ready = -1
            quiet = wall - self._last_labeled_wall >= self.route_delay
            keep = deque()
            for msg in self.queue:
                if (msg.src_ns <= ready or force
                        or (quiet and wall - msg.wall >= self.route_delay)):
                    self._route(msg)
                else:
                    keep.append(msg)
            self.queue = keep
        pending_src = min((m.src_ns for m in self.queue), default=None)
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

    def _custom(self, slot: EpisodeSlot, reason: str) -> dict:
        """The bag's gtmbmf/* custom_data (docs/bags.md)."""
        summ = slot.summary or {}
        length = int(summ["length"]) if "length" in summ else None
        contiguous = slot.step_set == set(range(slot.steps))
        complete = (slot.summary is not None and length == slot.steps and contiguous
                    and reason == "finished")
        term = slot.terminal or {}
        c = {"run_id": self.run_id, "episode": slot.index,
             "eval": "unknown" if slot.eval is None else int(slot.eval),
             "eval_ordinal": self._ordinal(slot) if slot.eval else "",
             "start_seq": slot.key.start_seq, "generation": slot.key.generation,
             "steps": slot.steps,
             "return": repr(float(summ["return"])) if "return" in summ else "",
             "length": "" if length is None else length,
             "terminated": int(bool(summ.get("terminated", term.get("terminated", 0)))),
             "truncated": int(bool(summ.get("truncated", term.get("truncated", 0)))),
             "complete": "true" if complete else "false",
             "closed_by": reason,
             "stamp": "receive" if (self.stamp == "receive" or not self.clock) else "sim",
             "obs_dim": slot.dims.get("obs_dim") or "", "act_dim": slot.dims.get("act_dim") or ""}
        if slot.late:
            c["late"] = ",".join(f"{k}:{v}" for k, v in sorted(slot.late.items()))
        return c

    def _close_slot(self, slot: EpisodeSlot, reason: str) -> None:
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
