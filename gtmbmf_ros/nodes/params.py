"""ROS parameters built from the core config's field specs (same text, same ranges).

Validation happens in the on-set callback (refuse with a reason, change nothing); the change
is applied in the post-set callback, following ros2/demos' parameter pattern.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, Callable, Iterable

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.config import Config, FieldSpec, spec_by_name

_PTYPE = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
          list: ParameterType.PARAMETER_INTEGER_ARRAY,
          tuple: ParameterType.PARAMETER_STRING_ARRAY}
INT64_MAX = 2**63 - 1


@dataclass(frozen=True)
class NodeParam:
    """A node-only parameter (not part of the core config), described the same way."""

    name: str
    type: type
    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    read_only: bool = False
    choices: tuple | None = None

    def check(self, value: Any) -> str | None:
        if self.type is tuple:   # string array
            ok = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
            return None if ok else f"{self.name}: expected a list of strings"
        return FieldSpec("node", self.name, self.type, self.default, self.doc, self.lo,
                         self.hi, self.choices, self.read_only).check(value)


def descriptor(spec: FieldSpec | NodeParam) -> ParameterDescriptor:
    doc = spec.doc + (f" One of: {', '.join(spec.choices)}." if spec.choices else "")
    d = ParameterDescriptor(name=spec.name, type=_PTYPE[spec.type], description=doc,
                            read_only=spec.read_only)
    if spec.type is int and spec.lo is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.lo),
                                        to_value=int(min(spec.hi, INT64_MAX)), step=1)]
    elif spec.type is float and spec.lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                     to_value=float(spec.hi), step=0.0)]
    return d


def _ros_value(value: Any, ptype: type | None = None) -> Any:
    if isinstance(value, (list, tuple)):
        if not value and ptype is tuple:   # an empty list carries no element type
            return Parameter.Type.STRING_ARRAY
        return list(value)
    return value


def declare_config(node: Node, cfg: Config, names: Iterable[str]) -> None:
    """Declare the named config fields (values from a params file override ``cfg``)."""
    specs = spec_by_name()
    for name in names:
        spec = specs[name]
        current = cfg.flat()[name]
        value = node.declare_parameter(name, _ros_value(current), descriptor(spec)).value
        cfg.set_flat(name, list(value) if spec.type is list else value)   # a params-file value, validated like any other


def declare_node_params(node: Node, params: Iterable[NodeParam]) -> dict[str, Any]:
    out = {}
    for p in params:
        param = node.declare_parameter(p.name, _ros_value(p.default, p.type), descriptor(p))
        value = param.value if param.type_ != Parameter.Type.NOT_SET else []
        if value is None:
            value = []
        value = list(value) if p.type in (list, tuple) else value
        reason = p.check(value)
        if reason:
            raise ValueError(reason)
        out[p.name] = value
    return out


class ParamGate:
    """Wires on-set validation and post-set application for one node.

    ``validate(changes) -> reason | None`` sees the whole batch (so an atomic
    ``stage=2, horizon=3`` is judged as a combination); ``apply(changes)`` runs after the
    values are stored.  ``mirror()`` lets the node publish its own state as parameter values
    without re-applying it; the skip is per thread, so an outside change arriving on the
    executor while the training thread mirrors is still validated and applied.
    """

    def __init__(self, node: Node, checks: dict[str, Callable[[Any], str | None]],
                 validate: Callable[[dict[str, Any]], str | None],
                 apply: Callable[[dict[str, Any]], None]) -> None:
        self.node, self.checks, self._validate, self._apply = node, checks, validate, apply
        self._local = threading.local()
        self._mirror_lock = threading.Lock()
        self.refused = 0
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    @property
    def _mirroring(self) -> bool:
        return getattr(self._local, "mirroring", False)

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        if self._mirroring:
            return SetParametersResult(successful=True)
        changes = {p.name: p.value for p in params}
        for name, value in changes.items():
            check = self.checks.get(name)
            reason = check(value) if check else None
            if reason:
                return self._refuse(reason)
        reason = self._validate(changes)
        if reason:
            return self._refuse(reason)
        return SetParametersResult(successful=True)

    def _refuse(self, reason: str) -> SetParametersResult:
        self.refused += 1
        self.node.get_logger().warning(f"parameter change refused: {reason}")
        return SetParametersResult(successful=False, reason=reason)

    def _post_set(self, params: list[Parameter]) -> None:
        if not self._mirroring:
            self._apply({p.name: p.value for p in params})

    def mirror(self, values: dict[str, Any]) -> None:
        """Publish the node's own state (e.g. the schedule's H) as parameter values."""
        with self._mirror_lock:
            self._local.mirroring = True
            try:
                self.node.set_parameters([Parameter(k, value=v) for k, v in values.items()])
            finally:
                self._local.mirroring = False


def config_checks(names: Iterable[str]) -> dict[str, Callable[[Any], str | None]]:
    specs = spec_by_name()
    return {n: specs[n].check for n in names}
