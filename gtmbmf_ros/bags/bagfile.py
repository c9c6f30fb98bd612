"""One episode bag on disk: a rosbag2 folder with MCAP storage, written with ``rosbags``.

:class:`EpisodeBag` takes raw CDR and is crash-aware: a marker file while open, the pending
MCAP chunk flushed + fsynced on request, metadata.yaml written + fsynced at close.
:func:`write_bag` writes a whole bag in one call (recovery, tools, tests).

Flushing mid-episode uses rosbags internals. rosbags (tested: 0.11.9) has no public flush:
its MCAP storage keeps the current chunk in memory until the chunk reaches 1 MiB or the bag
closes, so a SIGKILL would lose the whole episode. :meth:`EpisodeBag.flush` therefore
closes the pending chunk with the storage's ``close_chunk()`` and flushes its file object
(``storage.chunk``, ``storage.close_chunk``, ``storage.bio``). Should a rosbags release
change them, recording refuses to start (:func:`check_flush_support`, run by the recorder)
and a bag refuses to open or to flush with :class:`FlushUnsupported`, instead of silently
keeping everything in memory.
"""
from __future__ import annotations

import functools
import os
import tempfile
import time
from collections import Counter
from collections.abc import Mapping as MappingABC
from pathlib import Path
from typing import Callable, Iterable, Mapping

from ..wire.qos import QosSpec
from . import CUSTOM_PREFIX, MARKER, METADATA, typestore

ROSBAGS_TESTED = "0.11.9"       # the rosbags release whose MCAP internals flush() was checked on


class FlushUnsupported(RuntimeError):
    """The installed rosbags cannot flush an open bag (its MCAP writer internals changed)."""


def _rosbags_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rosbags")
    except PackageNotFoundError:
        return "(unknown version)"


def _unsupported(what: str) -> FlushUnsupported:
    return FlushUnsupported(
        f"rosbags {_rosbags_version()}: {what}; EpisodeBag.flush relies on it to put "
        f"messages on disk while an episode is recorded (checked with rosbags "
        f"{ROSBAGS_TESTED}: pip install rosbags=={ROSBAGS_TESTED})")


def _mcap_storage(writer):
    """The rosbags MCAP storage writer, checked for the internals flush() uses."""
    st = writer.storage
    missing = []
    if not callable(getattr(st, "close_chunk", None)):
        missing.append("close_chunk()")
    if not isinstance(getattr(getattr(st, "chunk", None), "msgs", None), MappingABC):
        missing.append("chunk.msgs")
    bio = getattr(st, "bio", None)
    if not all(callable(getattr(bio, m, None)) for m in ("flush", "fileno", "tell")):
        missing.append("bio (the open .mcap file)")
    if missing:
        raise _unsupported(f"its MCAP storage writer has no {', '.join(missing)}")
    return st


# ----------------------------------------------------------------------------- fsync
def fsync_path(path: Path) -> None:
    """fsync a file or a directory (best effort on platforms without dir fsync)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# ----------------------------------------------------------------------------- one bag
class EpisodeBag:
    """One rosbag2 MCAP folder. ``topics``: resolved topic name -> (type, [rosbags Qos]).

    While open the folder holds the .mcap and ``INCOMPLETE_RECORDING.txt`` but no
    metadata.yaml; :meth:`close` writes metadata.yaml (via rosbags), fsyncs the .mcap, the
    metadata and the folder, then removes the marker. ``flush()`` closes the pending MCAP
    chunk and fsyncs, so a SIGKILL loses at most one flush period of messages
    (recoverable with ``bags.recovery.recover``).
    """

    def __init__(self, path: Path, topics: Mapping[str, tuple[str, list]], fsync: bool = True):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        self.fsync = fsync
        self.writer = Writer(self.path, version=Writer.VERSION_LATEST,
                             storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        try:
            self._storage = _mcap_storage(self.writer)
        except FlushUnsupported:
            self.writer.abort()
            raise
        (self.path / MARKER).write_text(
            f"This bag was being recorded by pid {os.getpid()} (started "
            f"{time.strftime('%Y-%m-%d %H:%M:%S')}).\nIf that recorder is gone, the recording "
            f"was interrupted: there is no metadata.yaml.\nRebuild what was flushed with:\n"
            f"  gtmbmf-bag recover {self.path}\n")
        ts = typestore()
        self.conns = {}
        for topic, (typ, qos) in topics.items():
            self.conns[topic] = self.writer.add_connection(
                topic, typ, typestore=ts, serialization_format="cdr",
                offered_qos_profiles=list(qos))
        self.counts: Counter = Counter()
        self.closed = False

    @property
    def mcap_path(self) -> Path:
        return self.path / f"{self.path.name}.mcap"

    def write(self, topic: str, log_ns: int, raw: bytes) -> None:
        self.writer.write(self.conns[topic], int(log_ns), raw)
        self.counts[topic] += 1

    def flush(self, background: Callable | None = None) -> None:
        """Close the pending chunk (if it holds messages), flush and fsync the .mcap.
        ``background(fn)``: run the fsync there (it is safe alongside further writes).
        Raises FlushUnsupported if the chunk did not reach the file."""
        if self.closed or self.writer.storage is None:
            return
        st = self._storage
        if not st.chunk.msgs:
            return                  # nothing new (schemas/channels alone wait for a message)
        before = st.bio.tell()
        st.close_chunk()
        if st.chunk.msgs or st.bio.tell() <= before:
            raise _unsupported("close_chunk() no longer writes the pending chunk to the file")
        st.bio.flush()
        if self.fsync:
            fd = st.bio.fileno()

            def sync():
                try:
                    os.fsync(fd)
                except OSError:
                    pass        # closed meanwhile: close() fsyncs anyway
            (background or (lambda f: f()))(sync)

    def close(self, custom: Mapping[str, object] | None = None) -> None:
        if self.closed:
            return
        if self.writer.storage is not None:      # idempotent if interrupted after this
            for k, v in (custom or {}).items():
                self.writer.set_custom_data(CUSTOM_PREFIX + k, str(v))
            self.writer.close()
        if self.fsync:
            fsync_path(self.mcap_path)
            fsync_path(self.path / METADATA)
        try:
            (self.path / MARKER).unlink()
        except FileNotFoundError:
            pass
        if self.fsync:
            fsync_path(self.path)
            fsync_path(self.path.parent)
        self.closed = True


@functools.lru_cache(maxsize=1)
def check_flush_support() -> None:
    """Write a one-message bag in a temporary folder, flush it and check the message reached
    the file; FlushUnsupported if not. Once per process (the recorder calls it at start)."""
    with tempfile.TemporaryDirectory(prefix="gtmbmf-flush-check-") as tmp:
        ts = typestore()
        raw = bytes(ts.serialize_cdr(ts.types["std_msgs/msg/Float64"](data=1.0),
                                     "std_msgs/msg/Float64"))
        bag = EpisodeBag(Path(tmp) / "check", {"/check": ("std_msgs/msg/Float64", [])},
                         fsync=False)
        try:
            size = bag.mcap_path.stat().st_size
            bag.write("/check", 1, raw)
            bag.flush()
            grew = bag.mcap_path.stat().st_size - size
        finally:
            bag.writer.abort()          # a throw-away file: no summary needed
        if grew < len(raw):
            raise _unsupported("a flushed message did not reach the .mcap file")


def write_bag(path: str | Path, topics: Mapping[str, str],
              messages: Iterable[tuple[str, int, bytes]],
              custom: Mapping[str, object] | None = None,
              qos: Mapping[str, Mapping] | None = None) -> Path:
    """Write a bag directly: ``topics`` name -> type, ``messages`` (topic, log_ns, cdr),
    ``qos`` name -> msg_schemas-style QoS mapping (default reliable, volatile, keep_last 10).
    Used by recovery, tools and tests (e.g. to write a bag with a malformed row)."""
    specs = {t: (typ, [QosSpec.from_dict((qos or {}).get(t, {})).to_rosbags()])
             for t, typ in topics.items()}
    bag = EpisodeBag(Path(path), specs, fsync=False)
    for topic, ns, raw in messages:
        bag.write(topic, ns, raw)
    bag.close(custom)
    return bag.path
