"""recorder node: the loop's topics -> one rosbag2 (MCAP) bag per episode.

Raw subscriptions (``raw=True``): the serialized CDR bytes are written unchanged, no
re-serialization. Splitting, naming, timestamps and crash semantics live in
:class:`gtmbmf_ros.bags.writer.RunRecorder` (pure Python); see docs/bags.md.

Parameters: ``RECORDER_PARAMS`` in ``gtmbmf_ros.core.node_params`` (all read-only after
start; README "Parameters" lists them).
"""
from __future__ import annotations

import re
import sys
import time
from pathlib import Path

from rclpy.node import Node

from ..bags import topic_spec
from ..bags.bagfile import FlushUnsupported, check_flush_support
from ..bags.router import RunRecorder
from ..core.node_params import RECORDER_PARAMS
from ..core.spec import ConfigError
from ..wire import import_interface
from ..wire.qos import QosSpec, rosbags_qos_from_rclpy
from .params import declare_node_params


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
        p = declare_node_params(self, RECORDER_PARAMS)   # split and stamp: checked choices
        record_dir, run_id, topics = p["record_dir"], p["run_id"], p["topics"]
        run_id = run_id or time.strftime("run_%Y%m%d-%H%M%S")
        try:
            self.run_dir = run_folder(record_dir, run_id)
        except ValueError as exc:     # run_node prints it as one line, exit status 2
            raise ConfigError(str(exc)) from None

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
        self.rec = RunRecorder(self.run_dir, specs, run_id=run_id,
                               close_grace_s=p["close_grace_s"],
                               route_delay_s=p["route_delay_s"],
                               flush_period_s=p["flush_period_s"], stamp=p["stamp"],
                               repeat_latched=p["repeat_latched"],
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
    return run_node(RecorderNode, args, name="recorder")


if __name__ == "__main__":
    sys.exit(main())
