"""recorder node: the loop's topics -> one rosbag2 (MCAP) bag per episode.

Raw subscriptions (``raw=True``): the serialized CDR bytes are written unchanged, no
re-serialization. Splitting, naming, timestamps and crash semantics live in
:class:`gtmbmf_ros.bags.writer.RunRecorder` (pure Python); see docs/bags.md.

Parameters (all read-only after start):
  record_dir      folder holding the runs (default "bags")
  run_id          run folder name; "" = run_<YYYYmmdd-HHMMSS>. A plain name (letters, digits,
                  '.', '_', '-'; no '/', no leading '.'): the run folder is always created
                  inside record_dir, never elsewhere (``../x`` or ``/abs`` are refused)
  split           "episode" (one bag per episode; the only mode)
  topics          names to record; relative names follow the node namespace
                  (default: observation command reward joint_states transition episode
                  actor_weights learner_status /clock /parameter_events; add /rosout, or
                  "name:pkg/msg/Type" for anything else)
  stamp           "auto" (sim time from /clock when it is published, else receive
                  time) or "receive"
  close_grace_s   seconds an episode bag stays open after its end (late messages)
  route_delay_s   longest a message waits for the observation that tells its episode
  flush_period_s  seconds between MCAP chunk flush + fsync of open bags (crash window)
  repeat_latched  also write the latest transient_local message (actor_weights) at the
                  start of every episode bag, so each bag replays on its own (default
                  false: the pendulum actor is ~0.5 MB, 3-4x the rest of a 200-step bag)
"""
from __future__ import annotations

import re
import sys
import time
from pathlib import Path

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from rclpy.node import Node

from ..bags import DEFAULT_TOPICS, topic_spec
from ..bags.bagfile import FlushUnsupported, check_flush_support
from ..bags.router import RunRecorder
from ..wire import import_interface
from ..wire.qos import QosSpec, rosbags_qos_from_rclpy


MIN_DEPTH, MIN_DEPTH_LATCHED = 100, 4
RUN_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")


def run_folder(record_dir: str, run_id: str) -> Path:
    """``record_dir/run_id``, refusing a run_id that is not a plain folder name (path
    traversal such as ``../../x``, an absolute path, a separator, a hidden name)."""
    if not RUN_ID.fullmatch(run_id) or run_id in (".", ".."):
        raise ValueError(f"run_id={run_id!r}: must be a plain folder name (letters, digits, "
                         "'.', '_', '-', not starting with '.'); it is created inside "
                         "record_dir")
    root = Path(record_dir).expanduser().resolve()
    run_dir = (root / run_id).resolve()
    if run_dir.parent != root:          # e.g. record_dir/run_id is a symlink elsewhere
        raise ValueError(f"run_id={run_id!r}: {root / run_id} resolves to {run_dir}, outside "
                         f"record_dir {root}")
    return run_dir


def _qos_profile(qos: QosSpec):
    """The schema QoS (reliability, durability) with a deeper queue: a recorder must not
    lose bursts (e.g. /clock is keep_last 1; one executor pass takes one message per
    topic). Transient-local topics (big actor_weights) get a small floor only."""
    return qos.deeper(MIN_DEPTH_LATCHED if qos.latched else MIN_DEPTH).to_rclpy()


class RecorderNode(Node):
    def __init__(self, **kw):
        super().__init__("recorder", **kw)
        ro = dict(read_only=True)
        S, A, D, B = (ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_STRING_ARRAY,
                      ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_BOOL)

        def p(name, default, typ, doc, rng=None):
            d = ParameterDescriptor(name=name, type=typ, description=doc, **ro)
            if rng:
                d.floating_point_range = [FloatingPointRange(from_value=rng[0], to_value=rng[1],
                                                             step=0.0)]
            return self.declare_parameter(name, default, d).value

        record_dir = p("record_dir", "bags", S, "Folder holding the run folders.")
        run_id = p("run_id", "", S, "Run folder name; empty = run_<YYYYmmdd-HHMMSS>.")
        split = p("split", "episode", S, "Bag split: 'episode' (one bag per episode).")
        topics = p("topics", list(DEFAULT_TOPICS), A,
                   "Topics to record (relative names follow the namespace).")
        stamp = p("stamp", "auto", S, "Log time: 'auto' (sim time from /clock if published, "
                                      "else receive time) or 'receive'.")
        grace = p("close_grace_s", 0.5, D, "Seconds an episode bag stays open after its end.",
                  (0.0, 60.0))
        delay = p("route_delay_s", 1.0, D, "Longest a message waits for the observation that "
                                           "tells its episode.", (0.0, 60.0))
        flush = p("flush_period_s", 1.0, D, "Seconds between chunk flush+fsync of open bags.",
                  (0.05, 3600.0))
        repeat = p("repeat_latched", False, B, "Re-write the latest transient_local message "
                                               "(actor_weights) at the start of each bag.")
        if split != "episode":
            raise ValueError(f"split={split!r}: only 'episode' is supported")
        if stamp not in ("auto", "receive"):
            raise ValueError(f"stamp={stamp!r}: use 'auto' or 'receive'")
        run_id = run_id or time.strftime("run_%Y%m%d-%H%M%S")
        try:
            self.run_dir = run_folder(record_dir, run_id)
        except ValueError as exc:
            self.get_logger().fatal(f"refusing to start: {exc}")
            raise SystemExit(f"recorder: refusing to start: {exc}") from None

        self._subs, specs = [], {}
        for entry in topics:
            spec = topic_spec(entry)
            resolved = self.resolve_topic_name(spec.name)
            if resolved in specs:
                continue
            self._subs.append(self.create_subscription(
                import_interface(spec.type), spec.name, self._callback_for(resolved),
                _qos_profile(spec.qos), raw=True))
            specs[resolved] = spec
        self.rec = RunRecorder(self.run_dir, specs, run_id=run_id, close_grace_s=grace,
                               route_delay_s=delay,
                               flush_period_s=flush, stamp=stamp, repeat_latched=repeat,
                               offered_qos=self._offered_qos,
                               log=lambda m: self.get_logger().info(m), background=True)
        self._timer = self.create_timer(0.05, self.rec.poll)
        # Ctrl-C never interrupts a bag write: run_node turns signals into a clean stop.
        self.get_logger().info(f"RECORDER READY {self.run_dir} topics={sorted(specs)}")

    def _callback_for(self, topic):
        def cb(raw, info):
            self.rec.on_message(topic, raw, info.get("source_timestamp", 0),
                                info.get("received_timestamp", 0))
        return cb

    def _offered_qos(self, topic: str) -> list:
        return [rosbags_qos_from_rclpy(i.qos_profile)
                for i in self.get_publishers_info_by_topic(topic)]

    def close(self):
        rec = getattr(self, "rec", None)
        if rec is not None:
            rec.close()
            self.get_logger().info(f"RECORDER CLOSED {self.run_dir}")


def main(args=None) -> int:
    from .runtime import run_node

    try:
        check_flush_support()       # bags that a crash would lose whole: refuse to record
    except FlushUnsupported as exc:
        print(f"recorder: refusing to start: {exc}", file=sys.stderr, flush=True)
        return 1
    return run_node(RecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
