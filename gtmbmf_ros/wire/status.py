"""Status helpers (learner_status, sim_status, policy_status): dict <->
diagnostic_msgs/DiagnosticArray (lazy imports)."""
from __future__ import annotations

from typing import Any, Mapping

OK, WARN, ERROR, STALE = 0, 1, 2, 3


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return repr(v)
    if hasattr(v, "item") and getattr(v, "ndim", 1) == 0:  # numpy / torch scalar
        return repr(v.item())
    return str(v)


def encode_status(values: Mapping[str, Any], name: str, level: int = OK, message: str = "",
                  hardware_id: str = "gtmbmf", stamp=None):
    """One DiagnosticStatus in a DiagnosticArray; values formatted with repr()
    for floats so they parse back exactly. ``stamp``: builtin_interfaces/Time."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    st = DiagnosticStatus(level=bytes([int(level)]), name=name, message=message,
                          hardware_id=hardware_id,
                          values=[KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()])
    arr = DiagnosticArray(status=[st])
    if stamp is not None:
        arr.header.stamp = stamp
    return arr


def node_status(node, values: Mapping[str, Any], level: int = OK, message: str = ""):
    """A node's status message: named by the node's fully qualified name (``/sim``,
    ``/env0/policy``, ``/learner``), the same rule for every node, and stamped with the node's
    clock, i.e. sim time when the node runs with ``use_sim_time``."""
    return encode_status(values, node.get_fully_qualified_name(), level, message,
                         stamp=node.get_clock().now().to_msg())


def decode_status(msg) -> dict[str, str]:
    """All KeyValues of all statuses (later statuses win); values stay strings."""
    out: dict[str, str] = {}
    for st in msg.status:
        for kv in st.values:
            out[kv.key] = kv.value
    return out


def as_number(s: str) -> float | int | str:
    try:
        return int(s)
    except ValueError:
        try:
            return float(s)
        except ValueError:
            return s
