"""Crash-safe checkpoints: write to a temp file, fsync, rename; load without unpickling code.

``torch.load(weights_only=True)`` only rebuilds tensors and plain containers, so a foreign or
malicious file cannot run code; a missing format marker or a torn file is refused with a clear
error instead of being half-loaded. What a checkpoint holds is the learning session's business
(``core/session.py``); this module only moves bytes safely.
"""
from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path
from typing import Any

import torch

FORMAT = "gtmbmf_ros-checkpoint-v2"
# v1: the in-process trainer ("progress") and the learner node ("learner") wrote different
# payloads under this marker; the session still reads both.
OLD_FORMATS = ("gtmbmf_ros-checkpoint-v1",)
NO_SPACE = (errno.ENOSPC, errno.EDQUOT)


class CheckpointError(RuntimeError):
    """The file is not a complete gtmbmf_ros checkpoint."""


class CheckpointWriteError(OSError):
    """The checkpoint could not be written; the previous file (if any) is untouched."""

    def __str__(self) -> str:       # the one line, without OSError's "[Errno 28]" prefix
        return self.strerror or super().__str__()


class _Writer:
    """Hands torch.save an unbuffered Python file object that writes all it is given or
    raises: torch's zip writer ignores a short count, and a disk that fills mid-record first
    takes part of a write (a short count) and refuses only the next one, which used to end
    in torch's 'unexpected pos' enforce error instead of the OSError."""

    def __init__(self, f) -> None:
        self.f = f

    def write(self, data) -> int:
        view = memoryview(data).cast("B")
        done = 0
        while done < len(view):
            n = self.f.write(view[done:])
            if not n:       # None (would block) or 0: nothing more goes in
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            done += n
        return done

    def flush(self) -> None:
        self.f.flush()


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    """Atomically replace ``path`` with ``payload`` (a reader sees the old or the new file).

    Raises :class:`CheckpointWriteError` with one line (``no space left writing <file>;
    previous checkpoint kept``) when the disk is full; the temp file is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb", buffering=0) as f:
            torch.save({"format": FORMAT, **payload}, _Writer(f))
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except (OSError, RuntimeError) as err:
        Path(tmp).unlink(missing_ok=True)
        exc = _os_error(err)    # torch may wrap the OSError in its own RuntimeError
        if exc is None:
            raise
        kept = "previous checkpoint kept" if path.exists() else "no previous checkpoint"
        if exc.errno in NO_SPACE:
            raise CheckpointWriteError(exc.errno, f"no space left writing {path}; {kept}") \
                from None
        raise CheckpointWriteError(exc.errno, f"cannot write {path} "
                                   f"({exc.strerror or exc}); {kept}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def _os_error(exc: BaseException | None) -> OSError | None:
    """The OSError behind ``exc`` (itself, or along its cause/context chain), or None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, OSError):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def stale_temps(path: str | Path) -> list[Path]:
    """Temp files that save_checkpoint(path) left behind when killed mid-write (never read)."""
    path = Path(path)
    return sorted(path.parent.glob(f".{path.name}.*.tmp"))


def _reason(exc: Exception) -> str:
    """One line for a refused file (torch's own text is long and suggests unpickling)."""
    text = str(exc).strip()
    if "Weights only load failed" in text:
        return ("torn or not a torch file, or it holds objects other than tensors and plain "
                "containers; nothing in it was unpickled")
    return f"{type(exc).__name__}: {text.splitlines()[0] if text else 'unreadable'}"


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint written by :func:`save_checkpoint` (this format or an older one),
    refusing anything else."""
    path = Path(path)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as exc:  # torn, corrupt, or would need arbitrary unpickling
        raise CheckpointError(f"{path}: not a loadable gtmbmf_ros checkpoint "
                              f"({_reason(exc)})") from None
    if not isinstance(payload, dict) or payload.get("format") not in (FORMAT, *OLD_FORMATS):
        raise CheckpointError(f"{path}: not a gtmbmf_ros checkpoint (format marker missing)")
    return payload
