"""One parameter description for everything configurable: config fields and node-only settings.

A :class:`ParamSpec` is what a ROS parameter descriptor, a README row, a params-file comment
and every validation (trainer ``--config``/``--set``, the launcher, ``ros2 param set``) are made
from, so a name, its documentation and its range exist in exactly one place. Plain Python:
the launcher and the doc generator read specs without importing rclpy.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

# Value types: ``list`` is a list of positive integers (layer widths), ``tuple`` a list of
# strings (ROS string array); the rest are the ROS scalar types.
TYPE_NAMES = {bool: "bool", int: "int", float: "float", str: "str", list: "int list",
              tuple: "string list"}


class ConfigError(ValueError):
    """A configuration value, key or file that cannot be used; the message is one line that
    names the key (and the file, where there is one) and the reason."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter. ``section`` is the config section (``model``, ``learn``, ...) for a
    config field, or the node (``sim``, ``policy``, ``learner``, ``recorder``) for a
    node-only parameter."""

    section: str
    name: str
    type: type
    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple | None = None
    read_only: bool = False
    extra_check: Callable[[Any], str | None] | None = None   # a format a range cannot say

    def coerce(self, value: Any) -> Any:
        if self.type is float and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if self.type in (list, tuple):
            return list(value)
        return value

    def check(self, value: Any) -> str | None:
        """Return why ``value`` is not acceptable, or None."""
        if value is None:
            return f"{self.name}: empty value (expected {TYPE_NAMES[self.type]})"
        if self.type is tuple:
            ok = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
            return None if ok else f"{self.name}: expected a list of strings"
        ok_types = {float: (float, int), int: (int,), bool: (bool,), str: (str,),
                    list: (list, tuple)}[self.type]
        if isinstance(value, bool) and self.type is not bool:
            return f"{self.name}: expected {self.type.__name__}, got bool"
        if not isinstance(value, ok_types):
            return f"{self.name}: expected {self.type.__name__}, got {type(value).__name__}"
        if self.type in (int, float):
            if value != value or value in (float("inf"), float("-inf")):
                return f"{self.name}: must be finite"
            if self.lo is not None and value < self.lo:
                return f"{self.name}: {value} is below the minimum {self.lo}"
            if self.hi is not None and value > self.hi:
                return f"{self.name}: {value} is above the maximum {self.hi}"
        if self.choices and value not in self.choices:
            return f"{self.name}: {value!r} is not one of {', '.join(self.choices)}"
        if self.type is list and not all(isinstance(v, int) and not isinstance(v, bool)
                                         and v > 0 for v in value):
            return f"{self.name}: expected a list of positive integers"
        if self.extra_check is not None:
            return self.extra_check(value)
        return None
