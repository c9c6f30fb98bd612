"""actor_weights codec: a state dict as one Float64MultiArray, no pickle.

Segments (one ``layout.dim`` each, stride = remaining length, see msg_schemas/README.md):

1. ``version`` (size 1): non-negative integer.
2. ``meta/<key>:<kind>``: kind ``int`` | ``float`` (size 1), ``vec`` (float
   vector, any size) or ``ivec`` (integer vector). The policy rebuilds its actor
   from obs_dim:int, act_dim:int, hidden:ivec, act_low:vec, act_high:vec, and
   gaussian:int where given (1: SAC's squashed Gaussian actor, whose last layer
   gives A means then A log stds; absent or 0: the deterministic mu).
3. ``<name>:<d0>x<d1>...``: one tensor, C order, size = product of the shape;
   ``<name>:`` is a 0-d tensor. ``<name>`` matches ``[A-Za-z0-9_.]+``.

Everything is validated on decode; any problem raises WireError(cause) and
the whole message is rejected (causes: type, layout, size, too_large, shape,
nonfinite, integer, range).
"""
from __future__ import annotations

import array
import math
import re
from typing import Any, Mapping

import numpy as np

from .errors import WireError

DEFAULT_LIMITS = {"max_total": 8_000_000, "max_segments": 1024, "max_ndim": 8,
                  "max_label_len": 256}
_NAME = re.compile(r"^[A-Za-z0-9_.]+$")
_SHAPE = re.compile(r"^(?:\d+(?:x\d+)*)?$")
_META_KINDS = ("int", "float", "vec", "ivec")
_MAX_INT = 2 ** 53
# what the receiving policy rebuilds its actor from (msg_schemas/actor_weights.yaml)
ACTOR_META = ("obs_dim", "act_dim", "hidden", "act_low", "act_high")


def _limits(limits):
    lim = dict(DEFAULT_LIMITS)
    if limits:
        lim.update({k: int(v) for k, v in limits.items() if k in DEFAULT_LIMITS})
    return lim


def _to_numpy(v) -> np.ndarray:
    if hasattr(v, "detach"):  # torch.Tensor, without importing torch
        v = v.detach().cpu().numpy()
    return np.asarray(v, np.float64)


def _meta_kind(v) -> str:
    if isinstance(v, (bool, int, np.integer)):
        return "int"
    if isinstance(v, (float, np.floating)):
        return "float"
    a = np.asarray(v)
    if a.ndim == 0:
        return "int" if np.issubdtype(a.dtype, np.integer) else "float"
    return "ivec" if np.issubdtype(a.dtype, np.integer) or a.dtype == bool else "vec"


def encode_weights(state: Mapping[str, Any], version: int, meta: Mapping[str, Any],
                   limits: Mapping[str, int] | None = None):
    """Build the actor_weights message. ``state`` values: numpy arrays or torch
    tensors (any float dtype; sent as float64). Raises WireError on bad input."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    lim = _limits(limits)
    if int(version) != version or not 0 <= version <= _MAX_INT:
        raise WireError("range", f"version {version!r}")
    labels, chunks = ["version"], [np.array([float(version)])]
    for key, v in meta.items():
        if not _NAME.match(key):
            raise WireError("layout", f"bad meta key {key!r}")
        kind = _meta_kind(v)
        a = np.asarray(v, np.float64).reshape(-1)
        if kind in ("int", "float") and a.size != 1:
            raise WireError("size", f"meta {key!r}")
        labels.append(f"meta/{key}:{kind}")
        chunks.append(a)
    for name, t in state.items():
        if not _NAME.match(name):
            raise WireError("layout", f"bad tensor name {name!r}")
        a = _to_numpy(t)
        if a.ndim > lim["max_ndim"]:
            raise WireError("shape", f"{name}: ndim {a.ndim}")
        labels.append(f"{name}:{'x'.join(str(d) for d in a.shape)}")
        chunks.append(a.reshape(-1))
    if len(labels) > lim["max_segments"]:
        raise WireError("too_large", f"{len(labels)} segments > {lim['max_segments']}")
    buf = np.concatenate(chunks) if chunks else np.empty(0)
    if buf.size > lim["max_total"]:
        raise WireError("too_large", f"{buf.size} values > {lim['max_total']}")
    if not np.isfinite(buf).all():
        raise WireError("nonfinite", "weights contain NaN/Inf")
    total = buf.size
    dims, rem = [], total
    for lab, c in zip(labels, chunks):
        dims.append(MultiArrayDimension(label=lab, size=int(c.size), stride=int(rem)))
        rem -= c.size
    msg = Float64MultiArray()
    msg.layout.dim = dims
    msg.layout.data_offset = 0
    msg.data = array.array("d", buf.tobytes())
    return msg


def decode_weights(msg, limits: Mapping[str, int] | None = None,
                   required_meta: tuple[str, ...] = ()
                   ) -> tuple[int, dict[str, Any], dict[str, np.ndarray]]:
    """-> (version, meta, state). meta values: int | float | np.ndarray (vec) |
    tuple[int, ...] (ivec). state: name -> float64 array with the sent shape."""
    lim = _limits(limits)
    if type(msg).__name__ != "Float64MultiArray" or not hasattr(msg, "layout"):
        raise WireError("type", f"expected Float64MultiArray, got {type(msg).__name__}")
    layout, data = msg.layout, msg.data
    dl = layout.dim
    if len(dl) > lim["max_segments"]:
        raise WireError("too_large", f"{len(dl)} segments > {lim['max_segments']}")
    if len(data) > lim["max_total"]:
        raise WireError("too_large", f"{len(data)} values > {lim['max_total']}")
    if isinstance(data, array.array) and data.typecode == "d":
        x = np.frombuffer(data, np.float64).copy()
    else:
        try:
            x = np.array(data, np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise WireError("type", "data not float64") from None
    if layout.data_offset != 0:
        raise WireError("layout", f"data_offset {layout.data_offset} != 0")
    if not dl or dl[0].label != "version" or dl[0].size != 1:
        raise WireError("layout", "first segment must be version (size 1)")
    total = x.size
    if dl[0].stride != total:
        raise WireError("size", f"len(data)={total}, dim[0].stride={dl[0].stride}")
    if not np.isfinite(x).all():
        raise WireError("nonfinite", "weights contain NaN/Inf")
    v = x[0]
    if v != np.floor(v):
        raise WireError("integer", f"version {v!r}")
    if not 0 <= v <= _MAX_INT:
        raise WireError("range", f"version {v!r}")
    meta: dict[str, Any] = {}
    state: dict[str, np.ndarray] = {}
    pos = 1
    for d in dl[1:]:
        lab, n, stride = d.label, d.size, d.stride
        if len(lab) > lim["max_label_len"]:
            raise WireError("layout", "label too long")
        if stride != total - pos:
            raise WireError("layout", f"{lab!r}: stride {stride}, expected {total - pos}")
        if pos + n > total:
            raise WireError("size", f"{lab!r}: segment runs past the data")
        seg = x[pos:pos + n]
        pos += n
        name, sep, spec = lab.rpartition(":")
        if not sep:
            raise WireError("layout", f"label {lab!r} has no ':'")
        if name.startswith("meta/"):
            key = name[5:]
            if not _NAME.match(key) or spec not in _META_KINDS:
                raise WireError("layout", f"bad meta label {lab!r}")
            if key in meta:
                raise WireError("layout", f"duplicate meta {key!r}")
            if spec in ("int", "float") and n != 1:
                raise WireError("size", f"meta {key!r} has {n} values")
            if spec in ("int", "ivec") and (seg != np.floor(seg)).any():
                raise WireError("integer", f"meta {key!r}")
            if spec == "int":
                meta[key] = int(seg[0])
            elif spec == "float":
                meta[key] = float(seg[0])
            elif spec == "ivec":
                meta[key] = tuple(int(t) for t in seg)
            else:
                meta[key] = seg
            continue
        if not _NAME.match(name) or not _SHAPE.match(spec):
            raise WireError("layout", f"bad tensor label {lab!r}")
        if name in state:
            raise WireError("layout", f"duplicate tensor {name!r}")
        shape = tuple(int(s) for s in spec.split("x")) if spec else ()
        if len(shape) > lim["max_ndim"]:
            raise WireError("shape", f"{name}: ndim {len(shape)}")
        # exact integers: a numpy product of huge dims overflows, or wraps round to n
        if math.prod(shape) != n:
            raise WireError("shape", f"{name}: shape {shape} does not hold {n} values")
        state[name] = seg.reshape(shape)
    if pos != total:
        raise WireError("size", f"segments cover {pos} of {total} values")
    missing = [k for k in required_meta if k not in meta]
    if missing:
        raise WireError("layout", f"missing meta {missing}")
    _check_meta(meta)
    return int(v), meta, state


def _check_meta(meta: dict):
    for k in ("obs_dim", "act_dim"):
        if k in meta and (not isinstance(meta[k], int) or meta[k] <= 0):
            raise WireError("range", f"meta {k}={meta[k]!r}")
    if "gaussian" in meta and meta["gaussian"] not in (0, 1):
        raise WireError("range", f"meta gaussian={meta['gaussian']!r}")
    if "hidden" in meta:
        h = meta["hidden"]
        if not isinstance(h, tuple) or any(s <= 0 for s in h):
            raise WireError("range", f"meta hidden={h!r}")
    lo, hi = meta.get("act_low"), meta.get("act_high")
    for b in (lo, hi):
        if b is not None and "act_dim" in meta and np.size(b) != meta["act_dim"]:
            raise WireError("shape", "act bounds size != act_dim")
    if lo is not None and hi is not None:
        if np.size(lo) != np.size(hi):
            raise WireError("shape", "act_low / act_high sizes differ")
        if (np.asarray(lo) > np.asarray(hi)).any():
            raise WireError("range", "act_low > act_high")
