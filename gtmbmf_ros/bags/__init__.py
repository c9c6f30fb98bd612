"""rosbag2 (MCAP) recording, reading and replay for the gtmbmf_ros topics.

Pure Python on top of ``rosbags`` (Jazzy typestore): nothing here imports rclpy, so bags
can be read, plotted and replayed into a ReplayBuffer on a machine without ROS. The
recorder *node* (``gtmbmf_ros.nodes.recorder``) is the only rclpy user; it feeds raw CDR
bytes into :class:`gtmbmf_ros.bags.router.RunRecorder`.

Modules: ``router`` (the live stream -> one bag per episode; its records in ``records``),
``bagfile`` (one bag on disk: EpisodeBag, write_bag), ``recovery`` (rebuild an interrupted
bag), ``reader`` (bags -> numpy), ``replay`` (bags -> ReplayBuffer), ``f64ma`` (cheap reads
of raw Float64MultiArray); ``writer`` re-exports the writing entry points.

Layout (one bag per episode, see docs/bags.md)::

    <record_dir>/<run_id>/run.yaml
    <record_dir>/<run_id>/ep000012_train/{metadata.yaml, ep000012_train.mcap}
    <record_dir>/<run_id>/eval000002_00/...   (1st episode of evaluation block 2)
    <record_dir>/<run_id>/ep000014_train/{ep000014_train.mcap, INCOMPLETE_RECORDING.txt}
                                         (interrupted: no metadata.yaml; `gtmbmf-bag recover`)
"""
from __future__ import annotations

import functools
import re
from dataclasses import dataclass

from ..wire.qos import QosSpec

STORE_NAME = "ROS2_JAZZY"
CUSTOM_PREFIX = "gtmbmf/"
METADATA = "metadata.yaml"
MARKER = "INCOMPLETE_RECORDING.txt"
RUN_FILE = "run.yaml"
# ep000012_train (training episode 12), eval000003_01 (2nd episode of eval block 3),
# ep000012_unknown (eval flag never seen); a trailing _<n> if the name already existed
EP_DIR_RE = re.compile(r"^(?:ep(?P<index>\d+)_(?P<kind>train|unknown)"
                       r"|eval(?P<block>\d+)_(?P<ordinal>\d+))(?:_(?P<dup>\d+))?$")

# Topics of the loop besides the msg_schemas ones: (name, type, qos)
_EXTRA = {
    "/parameter_events": ("rcl_interfaces/msg/ParameterEvent",
                          QosSpec("reliable", "volatile", "keep_last", 1000)),
    "/rosout": ("rcl_interfaces/msg/Log",
                QosSpec("reliable", "transient_local", "keep_last", 1000)),
}
_OTHER_QOS = QosSpec("reliable", "volatile", "keep_last", 100)   # a "name:pkg/msg/Type" topic
# Recorded by default (/rosout is optional: add it to the `topics` parameter): every
# msg_schemas topic naming `recorder` as a subscriber (tests/test_bags.py keeps this in
# sync), actor_weights, and /parameter_events.
DEFAULT_TOPICS = ("observation", "command", "reward", "joint_states", "transition", "episode",
                  "actor_weights", "learner_status", "learner_progress", "sim_status",
                  "policy_status", "evaluation", "evaluator_status", "/clock",
                  "/parameter_events")


@functools.lru_cache(maxsize=1)
def typestore():
    """The rosbags Jazzy typestore (cached); its RIHS01 hashes equal the stock ROS 2 ones
    (checked in tests/test_bags.py against share/<pkg>/msg/<T>.json and a live graph)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(getattr(Stores, STORE_NAME))


@dataclass(frozen=True)
class TopicSpec:
    """One recorded topic: ``name`` as given (relative or absolute), ROS type, the QoS its
    publishers use (the schema's)."""

    name: str
    type: str
    qos: QosSpec
    schema: str | None = None      # msg_schemas stem, for schema-coded topics

    @property
    def key(self) -> str:
        """Basename used to recognise the topic in a (possibly namespaced) bag."""
        return self.name.rstrip("/").rsplit("/", 1)[-1]

    @property
    def latched(self) -> bool:
        return self.qos.latched


def topic_spec(entry: str) -> TopicSpec:
    """``"transition"`` / ``"/clock"`` / ``"/parameter_events"`` / ``"name:pkg/msg/Type"``."""
    from ..wire import load_schema

    if ":" in entry:
        name, typ = entry.split(":", 1)
        return TopicSpec(name, typ, _OTHER_QOS)
    if entry in _EXTRA:
        typ, qos = _EXTRA[entry]
        return TopicSpec(entry, typ, qos)
    try:
        s = load_schema(entry)
    except FileNotFoundError:
        raise ValueError(f"unknown topic {entry!r}: not in msg_schemas; give it as "
                         f"'name:pkg/msg/Type'") from None
    if s.is_service:
        raise ValueError(f"{entry!r} is a service, not a topic")
    return TopicSpec(s.topic, s.type, s.qos_spec, schema=s.name)


def topic_key(topic: str) -> str:
    """'/robot1/transition' -> 'transition'; '/clock' -> 'clock'."""
    return topic.rstrip("/").rsplit("/", 1)[-1]


def episode_dir_name(index: int, eval_flag: bool | None, ordinal: int = 0) -> str:
    """Training episode ``index`` -> ep<index>_train; eval episode ``ordinal`` of eval block
    ``index`` -> eval<index>_<ordinal> (the sim numbers eval episodes by block)."""
    if eval_flag:
        return f"eval{int(index):06d}_{int(ordinal):02d}"
    return f"ep{int(index):06d}_{'unknown' if eval_flag is None else 'train'}"


def parse_dir_name(name: str) -> tuple[int | None, bool | None, int | None]:
    """Folder name -> (index, eval, ordinal); (None, None, None) if not ours."""
    m = EP_DIR_RE.match(name)
    if not m:
        return None, None, None
    if m["block"] is not None:
        return int(m["block"]), True, int(m["ordinal"])
    return int(m["index"]), (None if m["kind"] == "unknown" else False), None
