"""QoS of the wire contract, and its translation for rclpy and for rosbags.

msg_schemas spell a topic's QoS as ``{reliability, durability, history, depth}`` with the
names below; :class:`QosSpec` holds one, checked. The package translates QoS only here:
to an rclpy ``QoSProfile`` (publishers and subscriptions), to a rosbags ``Qos`` (the
offered QoS a bag records), and an rclpy profile seen in the graph to a rosbags ``Qos``.
rclpy and rosbags are imported lazily, so the wire layer imports without either.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Mapping

RELIABILITY = ("reliable", "best_effort")
DURABILITY = ("volatile", "transient_local")
HISTORY = ("keep_last", "keep_all")
FIELDS = ("reliability", "durability", "history", "depth")
# How rosbag2 writes RMW_DURATION_INFINITE (sec, nsec) in metadata.yaml.
INFINITE = (9223372036, 854775807)


@dataclass(frozen=True)
class QosSpec:
    """One topic's QoS in msg_schemas terms. The defaults are ROS 2's (rmw_qos_profile_default
    with keep_last 10); a schema file must name reliability and durability itself."""

    reliability: str = "reliable"
    durability: str = "volatile"
    history: str = "keep_last"
    depth: int = 10

    def __post_init__(self):
        problem = _problem(self)
        if problem:
            raise ValueError(f"qos: {problem}")

    @classmethod
    def from_dict(cls, d: Mapping, required: tuple[str, ...] = ()) -> "QosSpec":
        """A ``qos`` mapping -> QosSpec. Unknown keys, missing ``required`` keys and bad
        values raise ValueError naming the key."""
        if not isinstance(d, Mapping):
            raise ValueError(f"qos: expected a mapping, got {type(d).__name__}")
        unknown = sorted(set(d) - set(FIELDS), key=str)
        if unknown:
            raise ValueError(f"qos: unknown key {unknown[0]!r} (known: {', '.join(FIELDS)})")
        missing = [k for k in required if k not in d]
        if missing:
            raise ValueError(f"qos: missing key {missing[0]!r}")
        return cls(**d)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in FIELDS}

    @property
    def latched(self) -> bool:
        """Transient local: a late subscriber still gets the last samples."""
        return self.durability == "transient_local"

    def deeper(self, min_depth: int) -> "QosSpec":
        """The same QoS with a queue of at least ``min_depth``."""
        return replace(self, depth=max(self.depth, int(min_depth)))

    def to_rclpy(self):
        """rclpy ``QoSProfile``."""
        from rclpy import qos as q

        return q.QoSProfile(
            history={"keep_last": q.HistoryPolicy.KEEP_LAST,
                     "keep_all": q.HistoryPolicy.KEEP_ALL}[self.history],
            depth=self.depth,
            reliability={"reliable": q.ReliabilityPolicy.RELIABLE,
                         "best_effort": q.ReliabilityPolicy.BEST_EFFORT}[self.reliability],
            durability={"volatile": q.DurabilityPolicy.VOLATILE,
                        "transient_local": q.DurabilityPolicy.TRANSIENT_LOCAL}[self.durability])

    def to_rosbags(self):
        """rosbags ``Qos``: what a publisher with this QoS offers (deadline, lifespan and
        liveliness lease infinite, liveliness automatic: the rclpy defaults)."""
        from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                        QosReliability, QosTime)

        inf = QosTime(*INFINITE)
        return Qos(history=QosHistory[self.history.upper()], depth=self.depth,
                   reliability=QosReliability[self.reliability.upper()],
                   durability=QosDurability[self.durability.upper()],
                   deadline=inf, lifespan=inf, liveliness=QosLiveliness.AUTOMATIC,
                   liveliness_lease_duration=inf, avoid_ros_namespace_conventions=False)


def _problem(q: QosSpec) -> str | None:
    for key, allowed in (("reliability", RELIABILITY), ("durability", DURABILITY),
                         ("history", HISTORY)):
        v = getattr(q, key)
        if v not in allowed:
            return f"{key}={v!r}: use one of {', '.join(allowed)}"
    if isinstance(q.depth, bool) or not isinstance(q.depth, int) or q.depth < 1:
        return f"depth={q.depth!r}: must be an integer >= 1"
    return None


def rosbags_qos_from_rclpy(p):
    """An rclpy ``QoSProfile`` (e.g. a publisher's, from ``get_publishers_info_by_topic``) ->
    rosbags ``Qos``, as rosbag2 records offered QoS: DDS discovery does not carry the
    history, so it is often UNKNOWN with depth 0; unknown enum values map to UNKNOWN."""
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
