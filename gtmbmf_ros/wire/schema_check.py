"""Strict reading of msg_schemas files: every key known, every value of its type.

The loader (``schema.TopicSchema``) reads keys with defaults, so without this a typo such as
``finit: true`` would silently mean "no finiteness check". Every mapping the loader reads is
checked here (top level, ``qos``, ``limits``, each segment, each segment's ``validation``,
and the documentation lists ``keys``); an unknown key, a missing required key or a value of
the wrong type raises :class:`SchemaError` naming the file and the key. YAML files are read
with a loader that also refuses a key given twice in one mapping (PyYAML keeps the last).

Format: msg_schemas/README.md ("Fields").
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import yaml

from .errors import SchemaError
from .qos import DURABILITY, FIELDS as QOS_FIELDS, HISTORY, RELIABILITY
from .weights import DEFAULT_LIMITS

CODECS = ("segments", "weights")


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses a duplicate key in a mapping."""


def _mapping_no_duplicates(loader, node, deep=False):
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                              _mapping_no_duplicates)


def parse_schema_file(path: Path):
    """Parse one schema file as YAML, refusing duplicate keys (not yet checked: see
    :func:`check_schema`)."""
    try:
        with open(path) as f:
            return yaml.load(f, Loader=_StrictLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as e:
        raise SchemaError(str(path), "", f"not valid YAML: {e}") from None


# ----------------------------------------------------------------------------- value kinds
def _is_str(v) -> bool:
    return isinstance(v, str)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_bool(v) -> bool:
    return isinstance(v, bool)


def _is_str_list(v) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) for x in v)


def _is_units(v) -> bool:          # a string, or {field: units} (e.g. joint_states)
    return _is_str(v) or (isinstance(v, dict) and all(_is_str(k) and _is_str(x)
                                                      for k, x in v.items()))


def _one_of(*allowed) -> Callable[[Any], bool]:
    return lambda v: v in allowed


_KIND_TEXT = {_is_str: "a string", _is_int: "an integer", _is_number: "a number",
              _is_bool: "true or false", _is_str_list: "a list of strings",
              _is_units: "a string or a mapping of strings"}

# key -> (check, what it must be, required)
_TOPIC = {
    "topic": (_is_str, None, True), "type": (None, None, True), "qos": (None, None, True),
    "publisher": (_is_str, None, False), "subscribers": (_is_str_list, None, False),
    "units": (_is_units, None, False), "doc": (_is_str, None, False),
    "codec": (_one_of(*CODECS), f"one of {', '.join(CODECS)}", False),
    "plain_fallback": (_is_str, None, False), "limits": (None, None, False),
    "segments": (None, None, False), "keys": (None, None, False),
}
_SERVICE = {
    "service": (_is_str, None, True), "type": (None, None, True),
    "qos": (_one_of("services_default"), "services_default", False),
    "server": (_is_str, None, False), "clients": (_is_str_list, None, False),
    "units": (_is_units, None, False), "doc": (_is_str, None, False),
}
_QOS = {
    "reliability": (_one_of(*RELIABILITY), f"one of {', '.join(RELIABILITY)}", True),
    "durability": (_one_of(*DURABILITY), f"one of {', '.join(DURABILITY)}", True),
    "history": (_one_of(*HISTORY), f"one of {', '.join(HISTORY)}", False),
    "depth": (lambda v: _is_int(v) and v >= 1, "an integer >= 1", False),
}
assert set(_QOS) == set(QOS_FIELDS)
_LIMITS = {k: (lambda v: _is_int(v) and v >= 1, "an integer >= 1", False)
           for k in DEFAULT_LIMITS}
_SEGMENT = {
    "label": (_is_str, None, True),
    "size": (lambda v: (_is_int(v) and v >= 0) or (_is_str(v) and v != ""),
             "an integer >= 0 or a dims symbol (e.g. obs_dim)", True),
    "units": (_is_str, None, False), "doc": (_is_str, None, False),
    "validation": (None, None, False),
}
_VALIDATION = {
    "finite": (_is_bool, None, False), "integer": (_is_bool, None, False),
    "min": (_is_number, None, False), "max": (_is_number, None, False),
    "one_of": (lambda v: isinstance(v, list) and len(v) > 0 and all(map(_is_number, v)),
               "a non-empty list of numbers", False),
}
_KEY_DOC = {"key": (_is_str, None, True), "units": (_is_str, None, False),
            "doc": (_is_str, None, False)}


def _check_mapping(src: str, where: str, d, spec: dict) -> None:
    if not isinstance(d, dict):
        raise SchemaError(src, where, f"expected a mapping, got {_kind(d)}")
    for key in d:
        if key not in spec:
            raise SchemaError(src, _join(where, key),
                              f"unknown key (known here: {', '.join(spec)})")
    for key, (check, what, required) in spec.items():
        if key not in d:
            if required:
                raise SchemaError(src, _join(where, key), "missing (required)")
            continue
        if check is not None and not check(d[key]):
            raise SchemaError(src, _join(where, key),
                              f"expected {what or _KIND_TEXT[check]}, got {d[key]!r}")


def _check_list(src: str, where: str, v) -> list:
    if not isinstance(v, list):
        raise SchemaError(src, where, f"expected a list, got {_kind(v)}")
    return v


def check_schema(raw, src: str) -> None:
    """Raise SchemaError unless ``raw`` (one parsed schema file) follows the format."""
    if not isinstance(raw, dict):
        raise SchemaError(src, "", f"expected a mapping at the top level, got {_kind(raw)}")
    if "service" in raw and "topic" in raw:
        raise SchemaError(src, "topic", "give either 'topic' or 'service', not both")
    service = "service" in raw
    _check_mapping(src, "", raw, _SERVICE if service else _TOPIC)
    typ = raw["type"]
    kind = "srv" if service else "msg"
    parts = typ.split("/") if isinstance(typ, str) else []
    if len(parts) != 3 or parts[1] != kind or not all(parts):
        raise SchemaError(src, "type", f"expected 'package/{kind}/Name', got {typ!r}")
    if not service:
        _check_mapping(src, "qos", raw["qos"], _QOS)
    if "limits" in raw:
        _check_mapping(src, "limits", raw["limits"], _LIMITS)
    labels = []
    for i, seg in enumerate(_check_list(src, "segments", raw.get("segments", []))):
        where = f"segments[{i}]"
        _check_mapping(src, where, seg, _SEGMENT)
        if seg["label"] in labels:
            raise SchemaError(src, f"{where}.label", f"label {seg['label']!r} given twice")
        labels.append(seg["label"])
        if "validation" in seg:
            v = seg["validation"]
            _check_mapping(src, f"{where}.validation", v, _VALIDATION)
            if "min" in v and "max" in v and v["min"] > v["max"]:
                raise SchemaError(src, f"{where}.validation", f"min {v['min']} > max {v['max']}")
    if "plain_fallback" in raw and raw["plain_fallback"] not in labels:
        raise SchemaError(src, "plain_fallback",
                          f"{raw['plain_fallback']!r} is not a segment label")
    for i, entry in enumerate(_check_list(src, "keys", raw.get("keys", []))):
        _check_mapping(src, f"keys[{i}]", entry, _KEY_DOC)


def _join(where: str, key) -> str:
    return f"{where}.{key}" if where else str(key)


def _kind(v) -> str:
    return "nothing" if v is None else type(v).__name__
