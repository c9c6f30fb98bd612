"""Reading the labelled scalars of a raw (CDR) Float64MultiArray, without rclpy.

The recorder routes messages by a few scalar segments (seq, episode, step, flags) before
anything validates them, and recovery counts transitions the same way; both need only
(label, size) pairs and the data, so this is a cheap read, not the schema codec.
"""
from __future__ import annotations

from typing import Iterable

import numpy as np

from . import typestore

F64MA = "std_msgs/msg/Float64MultiArray"


def parse_f64ma(raw: bytes) -> tuple[list[tuple[str, int]], np.ndarray]:
    """CDR Float64MultiArray -> ([(label, size)], data). Raises on malformed bytes."""
    m = typestore().deserialize_cdr(raw, F64MA)
    return [(d.label, int(d.size)) for d in m.layout.dim], np.asarray(m.data, np.float64)


def scalar_fields(dims: list[tuple[str, int]], data: np.ndarray, want: Iterable[str]) -> dict:
    """{label: float} for the size-1 segments named in ``want`` that the data covers."""
    out, pos = {}, 0
    for label, size in dims:
        if label in want and size == 1 and pos < data.size:
            out[label] = float(data[pos])
        pos += size
    return out
