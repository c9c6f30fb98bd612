"""ROS parameters built from the specs (same text, same ranges): one way for every node.

A node declares the config fields it reads and its node-only parameters, both described once
as ``ParamSpec``s (``core.config`` knobs, ``core.node_params`` for node-only ones)::

    declare_config(self, self.cfg, NODES["sim"].config)
    self.params = declare_node_params(self, SIM_PARAMS)

Every parameter gets a value (``ros2 param dump`` fetches them all in one request, and rclpy
answers nothing at all if one has none), and a params-file or ``-p`` value that does not fit
its spec stops the node with a one-line ConfigError. Validation of later changes happens in the
on-set callback (refuse with a reason, change nothing); the change is applied in the post-set
callback, following ros2/demos' parameter pattern.
"""
from __future__ import annotations

import threading
from typing import Any, Callable, Iterable

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.config import Config, spec_by_name
from ..core.spec import TYPE_NAMES, ConfigError, ParamSpec

_PTYPE = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
          list: ParameterType.PARAMETER_INTEGER_ARRAY,
          tuple: ParameterType.PARAMETER_STRING_ARRAY}
_ARRAY = {list: Parameter.Type.INTEGER_ARRAY, tuple: Parameter.Type.STRING_ARRAY}
INT64_MAX = 2**63 - 1


def descriptor(spec: ParamSpec, read_only: bool | None = None) -> ParameterDescriptor:
    doc = spec.doc + (f" One of: {', '.join(spec.choices)}." if spec.choices else "")
    d = ParameterDescriptor(name=spec.name, type=_PTYPE[spec.type], description=doc,
                            read_only=spec.read_only if read_only is None else read_only)
    if spec.type is int and spec.lo is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.lo),
                                        to_value=int(min(spec.hi, INT64_MAX)), step=1)]
    elif spec.type is float and spec.lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                     to_value=float(spec.hi), step=0.0)]
    return d


def declare(node: Node, spec: ParamSpec, default: Any = None) -> Any:
    """Declare one parameter (``default``: else the spec's) and return its value, the params
    file's or ``-p``'s when given, validated by ``spec.check``. ConfigError if unusable."""
    value = spec.default if default is None else default
    array = spec.type in _ARRAY
    # An empty list carries no element type (and rcl reads `[]` in a params file as no
    # value), so arrays are declared writable, given their value, then made read-only.
    initial = (list(value) or _ARRAY[spec.type]) if array else value
    try:
        param = node.declare_parameter(spec.name, initial,
                                       descriptor(spec, read_only=False if array else None))
    except InvalidParameterTypeException as exc:
        raise ConfigError(f"{spec.name}: wrong type (expected {TYPE_NAMES[spec.type]}): "
                          f"{exc}") from None
    except InvalidParameterValueException as exc:
        raise ConfigError(f"{spec.name}: {exc}") from None
    if param.type_ == Parameter.Type.NOT_SET:
        if not array:
            raise ConfigError(f"{spec.name}: no value")
        [result] = node.set_parameters([Parameter(spec.name, _ARRAY[spec.type], [])])
        if not result.successful:
            raise ConfigError(f"{spec.name}: {result.reason}")
        param = node.get_parameter(spec.name)
    if array and spec.read_only:
        node.set_descriptor(spec.name, descriptor(spec))
    value = list(param.value) if spec.type in _ARRAY else param.value
    reason = spec.check(value)
    if reason:
        raise ConfigError(reason)
    return spec.coerce(value)


def declare_config(node: Node, cfg: Config, names: Iterable[str] | None) -> None:
    """Declare the named config fields (None: all); values from a params file override
    ``cfg``."""
    specs = spec_by_name()
    flat = cfg.flat()
    for name in specs if names is None else names:
        cfg.set_flat(name, declare(node, specs[name], flat[name]))


def declare_node_params(node: Node, params: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare node-only parameters; returns {name: value}."""
    return {p.name: declare(node, p) for p in params}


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

