"""Crash-safe checkpoints: write to a temp file, fsync, rename; load without unpickling code.

``torch.load(weights_only=True)`` only rebuilds tensors and plain containers, so a foreign or
malicious file cannot run code; a missing format marker or a torn file is refused with a clear
error instead of being half-loaded.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

FORMAT = "gtmbmf_ros-checkpoint-v1"


class CheckpointError(RuntimeError):
    """The file is not a complete gtmbmf_ros checkpoint."""


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    """Atomically replace ``path`` with ``payload`` (a reader sees the old or the new file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save({"format": FORMAT, **payload}, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def _reason(exc: Exception) -> str:
    """One line for a refused file (torch's own text is long and suggests unpickling)."""
    text = str(exc).strip()
    if "Weights only load failed" in text:
        return ("torn or not a torch file, or it holds objects other than tensors and plain "
                "containers; nothing in it was unpickled")
    return f"{type(exc).__name__}: {text.splitlines()[0] if text else 'unreadable'}"


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint written by :func:`save_checkpoint`, refusing anything else."""
    path = Path(path)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as exc:  # torn, corrupt, or would need arbitrary unpickling
        raise CheckpointError(f"{path}: not a loadable gtmbmf_ros checkpoint "
                              f"({_reason(exc)})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a gtmbmf_ros checkpoint (format marker missing)")
    return payload
