"""msg_schemas loader and Float64MultiArray codec.

No rclpy import at module level (and none at all except ``rclpy.qos``, via
``wire.qos``, inside ``TopicSchema.qos_profile``); message classes (std_msgs, ...) are
imported lazily inside functions so this module imports on a machine without ROS. Schema
files are checked strictly when loaded (``wire.schema_check``).

Layout convention (see msg_schemas/README.md): one ``layout.dim`` per segment,
``label`` = segment label, ``size`` = segment length, ``stride`` = remaining
length from that dim on (so ``dim[0].stride == len(data)``), ``data_offset`` 0.

Speed notes (measured with the Jazzy wheels, 10k doubles): the generated
``msg.data`` setter, with field checks off (the default unless
ROS_PYTHON_CHECK_FIELDS=1), does ``array.array('d', value)``: given a numpy
array that iterates element by element (~250 us); given ``bytes`` it is a memcpy
(~6 us). With ROS_PYTHON_CHECK_FIELDS=1 only ``array.array('d')`` passes
quickly (a numpy array fails the Sequence assertion). So we always assign
``array.array('d', ndarray.tobytes())``. Reading: ``msg.data`` is an
``array.array('d')`` both on locally built and on received messages;
``np.frombuffer(msg.data, np.float64)`` is a zero-copy view (~0.5 us).
"""
from __future__ import annotations

import array
import functools
import importlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .errors import WireError
from .qos import QosSpec
from .schema_check import check_schema, parse_schema_file

MAX_EXACT_INT = 2 ** 53
_F64 = np.float64


# ----------------------------------------------------------------------------- paths
def schema_dir() -> Path:
    """Directory holding the msg_schemas YAML files.

    Order: $GTMBMF_MSG_SCHEMAS; ``gtmbmf_ros._paths.share_dir('msg_schemas')`` if
    that module exists (installed package); else ``<repo>/msg_schemas`` next to
    the package (source checkout).
    """
    env = os.environ.get("GTMBMF_MSG_SCHEMAS")
    if env:
        return Path(env)
    try:
        from gtmbmf_ros._paths import share_dir  # type: ignore

        p = Path(share_dir("msg_schemas"))
        if p.is_dir():
            return p
    except Exception:  # module absent, or share dir not installed
        pass
    return Path(__file__).resolve().parents[2] / "msg_schemas"


def import_interface(type_name: str):
    """'std_msgs/msg/Float64MultiArray' -> the class (lazy import)."""
    parts = type_name.split("/")
    if len(parts) != 3:
        raise ValueError(f"bad interface name {type_name!r}")
    mod = importlib.import_module(f"{parts[0]}.{parts[1]}")
    return getattr(mod, parts[2])


# ----------------------------------------------------------------------------- schema
@dataclass(frozen=True)
class Segment:
    label: str
    size: int | str          # int or symbol looked up in dims (obs_dim, act_dim)
    units: str = ""
    doc: str = ""
    finite: bool = False
    integer: bool = False
    min: float | None = None
    max: float | None = None
    one_of: tuple | None = None

    def resolve(self, dims: Mapping[str, int] | None) -> int:
        if isinstance(self.size, int):
            return self.size
        try:
            n = (dims or {})[self.size]
        except KeyError:
            raise KeyError(f"segment {self.label!r} needs dims[{self.size!r}]") from None
        if int(n) != n or n < 0:
            raise ValueError(f"dims[{self.size!r}] must be a non-negative int, got {n!r}")
        return int(n)

    @property
    def as_int(self) -> bool:
        return self.integer or (self.one_of is not None
                                and all(float(v).is_integer() for v in self.one_of))


class _Layout:
    """Everything encode/decode need for one dims assignment, precomputed."""

    __slots__ = ("sizes", "starts", "total", "expected_dims", "finite_mask",
                 "int_mask", "lo", "hi", "check_range", "one_of", "out")

    def __init__(self, segments: tuple[Segment, ...], dims):
        sizes = [s.resolve(dims) for s in segments]
        total = sum(sizes)
        starts, acc = [], 0
        for n in sizes:
            starts.append(acc)
            acc += n
        self.sizes, self.starts, self.total = tuple(sizes), tuple(starts), total
        self.expected_dims = [(s.label, n, total - st)
                              for s, n, st in zip(segments, sizes, starts)]
        fm = np.zeros(total, bool)
        im = np.zeros(total, bool)
        lo = np.full(total, -np.inf)
        hi = np.full(total, np.inf)
        one_of = []
        out = []   # (label, start, end, kind) kind: 'i' int scalar, 'f' float, 'a' array
        for s, n, st in zip(segments, sizes, starts):
            sl = slice(st, st + n)
            fm[sl] = s.finite or s.integer or s.one_of is not None
            im[sl] = s.integer
            if s.min is not None:
                lo[sl] = s.min
            if s.max is not None:
                hi[sl] = s.max
            if s.one_of is not None:
                one_of.append((s.label, st, st + n, frozenset(s.one_of),
                               np.asarray(s.one_of, _F64)))
            kind = "a" if (n != 1 or isinstance(s.size, str)) else ("i" if s.as_int else "f")
            out.append((s.label, st, st + n, kind))
        self.finite_mask = fm if fm.any() else None
        self.int_mask = im if im.any() else None
        self.check_range = bool(np.isfinite(lo).any() or np.isfinite(hi).any())
        self.lo, self.hi = lo, hi
        self.one_of = tuple(one_of)
        self.out = tuple(out)


class TopicSchema:
    """One msg_schemas/<name>.yaml (checked by ``schema_check.check_schema``: SchemaError
    naming ``source`` and the key if it breaks the format)."""

    def __init__(self, name: str, raw: dict, source: str | None = None):
        check_schema(raw, source or name)
        self.name = name
        self.raw = raw
        self.is_service = "service" in raw
        self.topic: str = raw.get("service") if self.is_service else raw["topic"]
        self.type: str = raw["type"]
        self.qos: Any = raw.get("qos")          # the mapping as written; "services_default"
        self.qos_spec: QosSpec | None = (QosSpec.from_dict(self.qos)
                                         if isinstance(self.qos, dict) else None)
        self.publisher = raw.get("publisher", raw.get("server"))
        self.subscribers = tuple(raw.get("subscribers", raw.get("clients", ())) or ())
        self.units = raw.get("units")
        self.doc = raw.get("doc", "")
        self.codec = raw.get("codec", "segments")
        self.plain_fallback = raw.get("plain_fallback")
        self.limits = dict(raw.get("limits") or {})
        segs = []
        for d in raw.get("segments") or ():
            v = d.get("validation") or {}
            size = d["size"]
            segs.append(Segment(
                label=str(d["label"]), size=size if isinstance(size, str) else int(size),
                units=str(d.get("units", "")), doc=str(d.get("doc", "")),
                finite=bool(v.get("finite", False)), integer=bool(v.get("integer", False)),
                min=None if v.get("min") is None else float(v["min"]),
                max=None if v.get("max") is None else float(v["max"]),
                one_of=None if v.get("one_of") is None else tuple(float(x) for x in v["one_of"]),
            ))
        self.segments: tuple[Segment, ...] = tuple(segs)
        self.labels = tuple(s.label for s in segs)
        self._layouts: dict = {}
        self._qos = None
        self._cls = None

    def __repr__(self):
        return f"TopicSchema({self.name!r}, topic={self.topic!r}, type={self.type!r})"

    # -- ROS side, all lazy --------------------------------------------------
    def msg_type(self):
        """The interface class (lazy import), e.g. std_msgs.msg.Float64MultiArray."""
        if self._cls is None:
            self._cls = import_interface(self.type)
        return self._cls

    def qos_profile(self):
        """rclpy QoSProfile built from `qos` (lazy ``rclpy.qos`` import, cached)."""
        if self._qos is None:
            if self.qos_spec is None:
                from rclpy import qos as q

                self._qos = q.qos_profile_services_default
            else:
                self._qos = self.qos_spec.to_rclpy()
        return self._qos

    # -- layouts -----------------------------------------------------------------
    def _layout(self, dims) -> _Layout:
        key = tuple(sorted(dims.items())) if dims else ()
        p = self._layouts.get(key)
        if p is None:
            p = self._layouts[key] = _Layout(self.segments, dims)
        return p

    def sizes(self, dims: Mapping[str, int] | None = None) -> dict[str, int]:
        p = self._layout(dims)
        return dict(zip(self.labels, p.sizes))

    def total_size(self, dims: Mapping[str, int] | None = None) -> int:
        return self._layout(dims).total

    def offsets(self, dims: Mapping[str, int] | None = None) -> dict[str, slice]:
        p = self._layout(dims)
        return {lab: slice(st, st + n) for lab, st, n in zip(self.labels, p.starts, p.sizes)}

    # -- codec -----------------------------------------------------------------
    def encode(self, values: Mapping[str, Any], dims: Mapping[str, int] | None = None,
               validate: bool = True):
        """dict label -> scalar/array  ->  message of `type`.

        Float64MultiArray: every segment must be given (cause ``missing``), with
        exactly its size (``size``); with ``validate`` the same checks as decode
        run (so a sim never publishes NaN). std_msgs/Float64: ``{"data": x}``.
        actor_weights (codec weights): ``{"version", "meta", "state"}``.
        """
        if self.codec == "weights":
            from .weights import encode_weights

            return encode_weights(values["state"], values["version"], values.get("meta") or {},
                                  limits=self.limits)
        if self.type == "std_msgs/msg/Float64":
            x = float(values["data"])
            if validate:
                self._check_scalar(x)
            return self.msg_type()(data=x)
        if self.type != "std_msgs/msg/Float64MultiArray":
            raise WireError("type", f"{self.name}: no codec for {self.type}")
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension

        p = self._layout(dims)
        buf = np.empty(p.total, _F64)
        for (label, st, en, _), n in zip(p.out, p.sizes):
            try:
                v = values[label]
            except KeyError:
                raise WireError("missing", f"{self.name}: no value for segment {label!r}") from None
            if n == 1 and isinstance(v, (int, float)):   # fast path for scalars
                buf[st] = v
                continue
            v = np.asarray(v, _F64)
            if v.size != n:
                raise WireError("size", f"{self.name}.{label}: {v.size} values, expected {n}")
            buf[st:en] = v.reshape(-1)
        if validate:
            self._validate(buf, p)
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label=lab, size=n, stride=stv)
                          for lab, n, stv in p.expected_dims]
        msg.layout.data_offset = 0
        msg.data = array.array("d", buf.tobytes())
        return msg

    def decode(self, msg, dims: Mapping[str, int] | None = None, allow_plain: bool = False
               ) -> dict[str, Any]:
        """Validated message -> dict label -> int | float | np.ndarray (float64, 1-D).

        Raises WireError(cause). ``allow_plain`` (only for schemas with
        ``plain_fallback``, i.e. `command` in real-time mode): a message with
        an empty layout and exactly len(<fallback segment>) values decodes to
        ``{<fallback>: array}``.
        """
        if self.codec == "weights":
            from .weights import ACTOR_META, decode_weights

            version, meta, state = decode_weights(msg, limits=self.limits,
                                                  required_meta=ACTOR_META)
            return {"version": version, "meta": meta, "state": state}
        if self.type == "std_msgs/msg/Float64":
            if type(msg).__name__ != "Float64" or not hasattr(msg, "data"):
                raise WireError("type", f"{self.name}: got {type(msg).__name__}")
            x = msg.data
            if not isinstance(x, float):
                raise WireError("type", f"{self.name}: data is {type(x).__name__}")
            self._check_scalar(x)
            return {"data": x}
        if type(msg).__name__ != "Float64MultiArray" or not hasattr(msg, "layout"):
            raise WireError("type", f"{self.name}: expected Float64MultiArray, got {type(msg).__name__}")
        p = self._layout(dims)
        layout = msg.layout
        data = msg.data
        if not isinstance(data, array.array) or data.typecode != "d":
            try:
                x = np.asarray(data, _F64).reshape(-1)
            except (TypeError, ValueError):
                raise WireError("type", f"{self.name}: data not float64") from None
        else:
            x = np.frombuffer(data, _F64)
        dl = layout.dim
        if len(dl) == 0 and allow_plain and self.plain_fallback:
            i = self.labels.index(self.plain_fallback)
            n = p.sizes[i]
            if x.size != n:
                raise WireError("size", f"{self.name}: plain command has {x.size} values, expected {n}")
            x = x.copy()
            seg = self.segments[i]
            if (seg.finite or seg.integer) and not np.isfinite(x).all():
                raise WireError("nonfinite", f"{self.name}.{seg.label}")
            return {self.plain_fallback: x}
        if layout.data_offset != 0:
            raise WireError("layout", f"{self.name}: data_offset {layout.data_offset} != 0")
        got = [(d.label, d.size, d.stride) for d in dl]
        if got != p.expected_dims:
            self._explain_layout(got, p, x.size)
        if x.size != p.total:
            raise WireError("size", f"{self.name}: len(data)={x.size}, layout says {p.total}")
        x = x.copy()   # own the memory: returned arrays are views of this copy
        self._validate(x, p)
        out = {}
        for label, st, en, kind in p.out:
            if kind == "a":
                out[label] = x[st:en]
            elif kind == "i":
                out[label] = int(x[st])
            else:
                out[label] = float(x[st])
        return out

    # -- checks ----------------------------------------------------------------
    def _explain_layout(self, got, p: _Layout, n_data: int):
        if len(got) != len(p.expected_dims):
            raise WireError("layout", f"{self.name}: {len(got)} dims, expected "
                                      f"{len(p.expected_dims)} ({', '.join(self.labels)})")
        # labels first, then sizes, then strides (a size mismatch changes strides too)
        for (gl, _, _), (el, _, _) in zip(got, p.expected_dims):
            if gl != el:
                raise WireError("layout", f"{self.name}: label {gl!r}, expected {el!r}")
        for (_, gs, _), (el, es, _) in zip(got, p.expected_dims):
            if gs != es:
                raise WireError("size", f"{self.name}.{el}: size {gs}, expected {es}")
        for (_, _, gst), (el, _, est) in zip(got, p.expected_dims):
            if gst != est:
                raise WireError("layout", f"{self.name}.{el}: stride {gst}, expected {est}")
        raise WireError("layout", self.name)  # pragma: no cover

    def _validate(self, x: np.ndarray, p: _Layout):
        if p.finite_mask is not None:
            bad = ~np.isfinite(x) & p.finite_mask
            if bad.any():
                raise WireError("nonfinite", f"{self.name}.{self._label_at(p, int(bad.argmax()))}")
        if p.int_mask is not None:
            bad = (x != np.floor(x)) & p.int_mask
            if bad.any():
                i = int(bad.argmax())
                raise WireError("integer", f"{self.name}.{self._label_at(p, i)} = {x[i]!r}")
        if p.check_range:
            bad = (x < p.lo) | (x > p.hi)
            if bad.any():
                i = int(bad.argmax())
                raise WireError("range", f"{self.name}.{self._label_at(p, i)} = {x[i]!r}")
        for label, st, en, allowed_set, allowed in p.one_of:
            # np.isin costs ~6 us; a set lookup on a scalar ~0.1 us (flags are scalars)
            ok = (x[st] in allowed_set) if en - st == 1 else np.isin(x[st:en], allowed).all()
            if not ok:
                raise WireError("range", f"{self.name}.{label} = {x[st:en].tolist()} not in "
                                         f"{sorted(allowed_set)}")

    def _check_scalar(self, x: float):
        s = self.segments[0] if self.segments else None
        if s is None:
            return
        if (s.finite or s.integer) and not np.isfinite(x):
            raise WireError("nonfinite", f"{self.name}.{s.label}")
        if (s.min is not None and x < s.min) or (s.max is not None and x > s.max):
            raise WireError("range", f"{self.name}.{s.label} = {x!r}")

    def _label_at(self, p: _Layout, i: int) -> str:
        for label, st, en, _ in p.out:
            if st <= i < en:
                return label if en - st == 1 else f"{label}[{i - st}]"
        return "?"


@functools.lru_cache(maxsize=None)
def load_schema(name: str) -> TopicSchema:
    """Load (cached) msg_schemas/<name>.yaml; ``name`` may also be a topic or
    service name ('sim/reset', '/clock')."""
    stem = name.strip("/").replace("/", "_")
    path = schema_dir() / f"{stem}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"no schema {name!r} at {path}")
    return read_schema(path)


def read_schema(path: str | Path) -> TopicSchema:
    """One schema file -> TopicSchema (not cached); SchemaError if it breaks the format."""
    path = Path(path)
    return TopicSchema(path.stem, parse_schema_file(path), source=str(path))


def schema_names() -> list[str]:
    return sorted(p.stem for p in schema_dir().glob("*.yaml"))
