"""Reading episode bags with ``rosbags`` (Jazzy typestore); no rclpy.

* :func:`find_bags`: the bag folders under a path (a bag, a run folder, a record folder).
* :func:`bag_info`: one bag's episode facts (from metadata custom_data, or the folder name
  for an interrupted bag).
* :func:`iter_messages`: ``(topic, msgtype, log_ns, msg)`` deserialized with rosbags.
* :func:`read_episode` / :func:`read_run`: per-episode numpy arrays (transitions,
  observations, commands, rewards, summary), validated with the msg_schemas codec.

Interrupted bags (no metadata.yaml) are never read: they are reported with a clear reason
(``gtmbmf-bag recover DIR`` rebuilds them).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from . import CUSTOM_PREFIX, MARKER, METADATA, parse_dir_name, topic_key, typestore


class Float64MultiArray:
    """Duck-typed stand-in for std_msgs/Float64MultiArray around a rosbags message, so
    ``TopicSchema.decode`` (which checks the class name) validates bag rows unchanged."""

    __slots__ = ("layout", "data")

    def __init__(self, layout, data):
        self.layout, self.data = layout, data


class Float64:
    __slots__ = ("data",)

    def __init__(self, data):
        self.data = data


def as_wire(msg, msgtype: str):
    """rosbags message -> object the wire codec accepts (Float64MultiArray / Float64)."""
    if msgtype == "std_msgs/msg/Float64MultiArray":
        return Float64MultiArray(msg.layout, np.asarray(msg.data, np.float64))
    if msgtype == "std_msgs/msg/Float64":
        return Float64(msg.data)
    return msg


# ----------------------------------------------------------------------------- discovery
def is_bag(p: Path) -> bool:
    return p.is_dir() and ((p / METADATA).is_file() or any(p.glob("*.mcap")))


def find_bags(path: str | Path) -> list[Path]:
    """A bag folder -> [it]; a run folder -> its bag folders (sorted); a folder of runs ->
    all their bags. Hidden folders (``.recover-*``) are ignored."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such bag or run folder")
    if is_bag(path):
        return [path]
    out = []
    for sub in sorted(p for p in path.iterdir() if p.is_dir() and not p.name.startswith(".")):
        if is_bag(sub):
            out.append(sub)
        else:
            out.extend(b for b in sorted(sub.iterdir())
                       if not b.name.startswith(".") and is_bag(b))
    return out


@dataclass
class EpisodeInfo:
    path: Path
    index: int | None
    eval: bool | None
    status: str          # complete | partial (closed, incomplete) | recovered | interrupted
    ordinal: int | None = None     # eval episodes: position in their eval block
    start_seq: int | None = None   # seq of the episode's first observation (run order)
    steps: int | None = None
    ret: float | None = None
    length: int | None = None
    terminated: bool | None = None
    truncated: bool | None = None
    message_count: int | None = None
    topics: dict = field(default_factory=dict)   # resolved topic -> (type, count, hash)
    custom: dict = field(default_factory=dict)
    reason: str = ""

    @property
    def readable(self) -> bool:
        return self.status != "interrupted"

    @property
    def kind(self) -> str:
        return "?" if self.eval is None else ("eval" if self.eval else "train")

    @property
    def label(self) -> str:
        """'train 12' / 'eval 3.1' (eval block 3, its 2nd episode)."""
        if self.index is None:
            return "?"
        return f"eval {self.index}.{self.ordinal or 0}" if self.eval else f"{self.kind} {self.index}"

    def sort_key(self):
        """Run order: by start_seq when known, else train/eval index."""
        return (self.start_seq if self.start_seq is not None else 2 ** 62,
                self.index if self.index is not None else -1, bool(self.eval),
                self.ordinal or 0, self.path.name)


def _int(v):
    try:
        return int(v)
    except (TypeError, ValueError):
        return None


def _float(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def bag_info(bag_dir: str | Path) -> EpisodeInfo:
    import yaml

    bag_dir = Path(bag_dir)
    index, ev, ordinal = parse_dir_name(bag_dir.name)
    meta_p = bag_dir / METADATA
    if not meta_p.is_file():
        why = ("recording in progress or interrupted (" + MARKER + " present)"
               if (bag_dir / MARKER).exists() else "no metadata.yaml")
        return EpisodeInfo(bag_dir, index, ev, "interrupted", ordinal=ordinal,
                           reason=f"{bag_dir}: {why}; not read. If no recorder is writing it, "
                                  f"rebuild it with `gtmbmf-bag recover {bag_dir}`")
    meta = yaml.safe_load(meta_p.read_text())["rosbag2_bagfile_information"]
    custom = {k[len(CUSTOM_PREFIX):]: v for k, v in (meta.get("custom_data") or {}).items()
              if k.startswith(CUSTOM_PREFIX)}
    topics = {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"],
                                            t["topic_metadata"].get("type_description_hash"))
              for t in meta.get("topics_with_message_count") or ()}
    if "episode" in custom and _int(custom["episode"]) is not None:
        index = _int(custom["episode"])
    if custom.get("eval") in ("0", "1"):
        ev = custom["eval"] == "1"
    if _int(custom.get("eval_ordinal")) is not None:
        ordinal = _int(custom["eval_ordinal"])
    if custom.get("recovered") == "true":
        status = "recovered"
    elif custom.get("complete") == "true":
        status = "complete"
    else:
        status = "partial"
    t, tr = _int(custom.get("terminated")), _int(custom.get("truncated"))
    return EpisodeInfo(bag_dir, index, ev, status, ordinal=ordinal,
                       start_seq=_int(custom.get("start_seq")), steps=_int(custom.get("steps")),
                       ret=_float(custom.get("return")), length=_int(custom.get("length")),
                       terminated=None if t is None else bool(t),
                       truncated=None if tr is None else bool(tr),
                       message_count=meta.get("message_count"), topics=topics, custom=custom,
                       reason="" if status == "complete" else
                       f"{bag_dir.name}: {status} (closed_by={custom.get('closed_by', '?')})")


def list_episodes(path: str | Path) -> list[EpisodeInfo]:
    return [bag_info(b) for b in find_bags(path)]


# ----------------------------------------------------------------------------- messages
def iter_messages(bag_dir: str | Path, keys: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, str, int, object]]:
    """Deserialized messages of one (closed) bag in log-time order. ``keys``: topic
    basenames to keep (e.g. {'transition'}); None = all. Messages rosbags cannot
    deserialize come out as ``(topic, msgtype, log_ns, DeserializeError)``."""
    from rosbags.rosbag2 import Reader

    keys = None if keys is None else set(keys)
    ts = typestore()
    with Reader(Path(bag_dir)) as r:
        conns = [c for c in r.connections if keys is None or topic_key(c.topic) in keys]
        if not conns:
            return
        for conn, t, raw in r.messages(connections=conns):
            try:
                msg = ts.deserialize_cdr(raw, conn.msgtype)
            except Exception as e:   # truncated / corrupt CDR
                msg = DeserializeError(str(e) or type(e).__name__)
            yield conn.topic, conn.msgtype, t, msg


class DeserializeError:
    """Placeholder for a message whose CDR could not be decoded."""

    def __init__(self, detail: str):
        self.detail = detail

    def __repr__(self):
        return f"DeserializeError({self.detail!r})"


# ----------------------------------------------------------------------------- arrays
TRANSITION_FIELDS = ("seq", "episode", "step", "obs", "action", "reward", "next_obs",
                     "terminated", "truncated", "eval")


@dataclass
class EpisodeData:
    info: EpisodeInfo
    dims: dict
    transitions: dict          # field -> array, sorted by (episode, step); plus "t" (log ns)
    observations: dict         # seq, episode, step, obs, eval, t
    commands: dict             # seq, action, t
    rewards: dict              # data, t
    summary: dict | None
    counts: Counter            # messages per topic key
    refused: Counter           # "<key>/<cause>" -> n

    @property
    def steps(self) -> int:
        return int(self.transitions["seq"].size)


def infer_dims(bag_dir: Path, info: EpisodeInfo | None = None) -> dict | None:
    """obs_dim / act_dim from custom_data, else from the first transition's layout."""
    info = info or bag_info(bag_dir)
    o, a = _int(info.custom.get("obs_dim")), _int(info.custom.get("act_dim"))
    if o and a:
        return {"obs_dim": o, "act_dim": a}
    for _, _, _, msg in iter_messages(bag_dir, {"transition", "observation", "command"}):
        if isinstance(msg, DeserializeError):
            continue
        sizes = {d.label: int(d.size) for d in msg.layout.dim}
        if "obs" in sizes and "action" in sizes:
            return {"obs_dim": sizes["obs"], "act_dim": sizes["action"]}
    return None


def _stack(rows: list[dict], fields: Iterable[str], dims: dict) -> dict:
    out = {}
    for f in fields:
        vals = [r[f] for r in rows]
        if vals and isinstance(vals[0], np.ndarray):
            out[f] = np.stack(vals) if vals else np.zeros((0,))
        else:
            out[f] = np.asarray(vals, np.float64 if f in ("reward", "data") else np.int64)
    out["t"] = np.asarray([r["t"] for r in rows], np.int64)
    return out


def _empty(fields: Iterable[str], dims: dict) -> dict:
    vec = {"obs": dims["obs_dim"], "next_obs": dims["obs_dim"], "action": dims["act_dim"]}
    out = {f: (np.zeros((0, vec[f])) if f in vec else
               np.zeros(0, np.float64 if f in ("reward", "data") else np.int64)) for f in fields}
    out["t"] = np.zeros(0, np.int64)
    return out


def read_episode(bag_dir: str | Path, dims: dict | None = None) -> EpisodeData:
    """Decode one closed bag into arrays. Rows the codec refuses are counted in
    ``refused`` and left out. Raises ValueError for an interrupted bag."""
    from ..wire import WireError, load_schema

    bag_dir = Path(bag_dir)
    info = bag_info(bag_dir)
    if not info.readable:
        raise ValueError(info.reason)
    dims = dims or infer_dims(bag_dir, info)
    if dims is None:
        raise ValueError(f"{bag_dir}: cannot tell obs_dim/act_dim (no transitions)")
    schemas = {k: load_schema(k) for k in ("transition", "observation", "command", "reward",
                                           "episode")}
    rows = {k: [] for k in schemas}
    counts, refused = Counter(), Counter()
    summary = None
    for topic, msgtype, t, msg in iter_messages(bag_dir):
        key = topic_key(topic)
        counts[key] += 1
        if key not in schemas:
            continue
        if isinstance(msg, DeserializeError):
            refused[f"{key}/deserialize"] += 1
            continue
        try:
            d = schemas[key].decode(as_wire(msg, msgtype), dims)
        except WireError as e:
            refused[f"{key}/{e.cause}"] += 1
            continue
        d["t"] = t
        if key == "episode":
            summary = d
        else:
            rows[key].append(d)
    rows["transition"].sort(key=lambda r: (r["episode"], r["step"], r["seq"]))
    rows["observation"].sort(key=lambda r: r["seq"])
    rows["command"].sort(key=lambda r: r["seq"])

    def arr(key, fields):
        return _stack(rows[key], fields, dims) if rows[key] else _empty(fields, dims)

    return EpisodeData(info=info, dims=dims,
                       transitions=arr("transition", TRANSITION_FIELDS),
                       observations=arr("observation", ("seq", "episode", "step", "obs", "eval")),
                       commands=arr("command", ("seq", "action")),
                       rewards=arr("reward", ("data",)),
                       summary=summary, counts=counts, refused=refused)


@dataclass
class RunData:
    episodes: list[EpisodeData]
    skipped: list[EpisodeInfo]      # interrupted bags (not read), with .reason

    def by_index(self, index: int, eval: bool = False, ordinal: int = 0) -> EpisodeData:
        """Training episode ``index`` (or eval block ``index``, episode ``ordinal``)."""
        for e in self.episodes:
            if e.info.index == index and bool(e.info.eval) == eval and (
                    not eval or (e.info.ordinal or 0) == ordinal):
                return e
        raise KeyError(f"{'eval' if eval else 'train'} episode {index} not in run")

    def train(self) -> list[EpisodeData]:
        return [e for e in self.episodes if e.info.eval is False]

    def evals(self) -> list[EpisodeData]:
        return [e for e in self.episodes if e.info.eval]


def read_run(path: str | Path, dims: dict | None = None) -> RunData:
    """Every readable episode bag under ``path``, in run order (start_seq)."""
    eps, skipped = [], []
    for b in find_bags(path):
        info = bag_info(b)
        if not info.readable:
            skipped.append(info)
            continue
        eps.append(read_episode(b, dims))
    eps.sort(key=lambda e: e.info.sort_key())
    return RunData(eps, skipped)
