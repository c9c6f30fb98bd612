"""DropCounter: count rejected messages per (topic, cause), log each new cause once."""
from __future__ import annotations

from collections import Counter
from typing import Callable

from .errors import WireError


class DropCounter:
    """Usage in a node callback::

        try:
            d = schema.decode(msg, dims)
        except WireError as e:
            self.drops.drop("observation", e)
            return

    ``log`` (e.g. ``node.get_logger().warning``) is called once per new
    (topic, cause) pair with a message containing the first detail; later drops
    of the same pair are only counted.
    """

    def __init__(self, log: Callable[[str], object] | None = None):
        self._log = log
        self._counts: Counter = Counter()

    def drop(self, topic: str, cause: "str | WireError", detail: str = "") -> int:
        """Record one drop; returns the new count for (topic, cause)."""
        if isinstance(cause, WireError):
            detail = detail or cause.detail
            cause = cause.cause
        key = (topic, str(cause))
        self._counts[key] += 1
        n = self._counts[key]
        if n == 1 and self._log is not None:
            self._log(f"dropping {topic} messages: {cause}"
                      + (f" ({detail})" if detail else "")
                      + " [logged once per cause; counts in status]")
        return n

    def count(self, topic: str | None = None, cause: str | None = None) -> int:
        return sum(n for (t, c), n in self._counts.items()
                   if (topic is None or t == topic) and (cause is None or c == cause))

    @property
    def total(self) -> int:
        return sum(self._counts.values())

    def as_dict(self) -> dict[str, int]:
        """{'dropped/<topic>/<cause>': n}, the learner_status key convention."""
        return {f"dropped/{t}/{c}": n for (t, c), n in sorted(self._counts.items())}

    def reset(self) -> None:
        self._counts.clear()
