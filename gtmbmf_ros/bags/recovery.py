"""Rebuilding an interrupted episode bag (no metadata.yaml) from its summary-less .mcap.

What a SIGKILL leaves of an open :class:`~gtmbmf_ros.bags.bagfile.EpisodeBag` is an MCAP
stream cut after the last flushed chunk; every complete record before the cut is kept.
"""
from __future__ import annotations

import shutil
from pathlib import Path
from typing import Callable

from . import METADATA, parse_dir_name
from .bagfile import fsync_path, write_bag
from .f64ma import parse_f64ma, scalar_fields


def recover(bag_dir: str | Path, log: Callable[[str], object] = print) -> Path:
    """Rebuild an interrupted bag (a folder with a .mcap but no metadata.yaml).

    Reads the .mcap as a stream (no summary / index needed), keeps every complete record
    (messages in chunks that were flushed before the crash), writes a new bag with the same
    name and metadata (custom_data complete=false, recovered=true), and replaces the
    folder. Returns the folder. Raises ValueError if there is nothing to recover.
    """
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    bag_dir = Path(bag_dir)
    if (bag_dir / METADATA).exists():
        raise ValueError(f"{bag_dir} has a metadata.yaml: it is complete, nothing to recover")
    mcaps = sorted(bag_dir.glob("*.mcap"))
    if not mcaps:
        raise ValueError(f"{bag_dir}: no .mcap file")
    schemas, channels, msgs = {}, {}, []
    truncated = False
    with open(mcaps[0], "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    msgs.append(rec)
        except Exception as e:  # the cut tail: mcap raises EndOfFile, McapError, ValueError...
            truncated = True
            log(f"recover: {mcaps[0].name}: stream ends early ({type(e).__name__}); "
                f"keeping the {len(msgs)} complete messages before it")
    if not channels:
        raise ValueError(f"{bag_dir}: no complete channel records in {mcaps[0].name} "
                         f"(killed before the first flush); nothing to recover")
    topics = {}
    for ch in channels.values():
        topics[ch.topic] = schemas[ch.schema_id].name if ch.schema_id in schemas else None
    topics = {t: typ for t, typ in topics.items() if typ}
    tmp_root = bag_dir.parent / f".recover-{bag_dir.name}"
    if tmp_root.exists():
        shutil.rmtree(tmp_root)
    tmp_root.mkdir()
    new = tmp_root / bag_dir.name
    custom = {"complete": "false", "recovered": "true", "closed_by": "recovered",
              "stream_truncated": str(truncated).lower()}
    index, ev, ordinal = parse_dir_name(bag_dir.name)
    if index is not None:
        custom["episode"] = index
        custom["eval"] = "unknown" if ev is None else int(ev)
        if ordinal is not None:
            custom["eval_ordinal"] = ordinal
    steps, starts = set(), set()
    by_ch = {cid: ch.topic for cid, ch in channels.items()}
    for m in msgs:
        t = by_ch.get(m.channel_id)
        if t is not None and t.rsplit("/", 1)[-1] == "transition":
            try:
                dims, data = parse_f64ma(bytes(m.data))
                f = scalar_fields(dims, data, ("step", "seq"))
                if "step" in f:
                    steps.add(int(f["step"]))
                    if "seq" in f:
                        starts.add(int(f["seq"]) - int(f["step"]))
            except Exception:
                pass
    custom["steps"] = len(steps)
    if starts:
        custom["start_seq"] = min(starts)
    write_bag(new, topics, ((by_ch[m.channel_id], m.log_time, bytes(m.data)) for m in msgs
                            if by_ch.get(m.channel_id) in topics), custom=custom)
    old = tmp_root / (bag_dir.name + ".orig")
    bag_dir.rename(old)
    new.rename(bag_dir)
    shutil.rmtree(tmp_root)
    fsync_path(bag_dir.parent)
    log(f"recover: {bag_dir}: {len(msgs)} messages on {len(topics)} topics, "
        f"{len(steps)} transitions (marked complete=false, recovered=true)")
    return bag_dir
