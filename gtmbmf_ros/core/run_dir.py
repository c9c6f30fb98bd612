"""The run-directory rule: a run never silently replaces an earlier one.

A directory holding a previous run (a checkpoint, or rows in its CSV logs) is entered only to
continue it (``resume``, which needs the checkpoint) or to replace it (``overwrite``). The
session applies it, so the trainer and the learner node follow it alike.
"""
from __future__ import annotations

from pathlib import Path

from .results import data_rows

CHECKPOINT = "checkpoint.pt"


class SessionError(RuntimeError):
    """A session cannot start here (run directory, checkpoint); the text is one line."""


def previous_run(out: Path) -> list[str]:
    """The files that make ``out`` hold a previous run: a checkpoint, or logged rows."""
    found = [CHECKPOINT] if (out / CHECKPOINT).exists() else []
    return found + [n for n in ("episodes.csv", "evals.csv") if data_rows(out / n)]


def check_run_dir(out: Path, resume: bool, overwrite: bool) -> None:
    """Raise :class:`SessionError` if the run-directory rule refuses a start into ``out``;
    changes nothing (the launcher asks before it starts a node)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SessionError(f"out_dir {out} is a file, not a directory")
    ckpt = out / CHECKPOINT
    if resume and overwrite:
        raise SessionError("resume and overwrite are both set: resume continues the run in "
                           f"{out}, overwrite replaces it; set one")
    if resume:
        if not ckpt.exists():
            raise SessionError(f"resume: true but there is no {ckpt} to continue; set "
                               "resume: false to start a new run")
        return
    found = previous_run(out) if out.exists() else []
    if found and not overwrite:
        raise SessionError(f"{out} holds a previous run ({', '.join(found)}); set resume: true "
                           "to continue it or overwrite: true to replace it, or choose another "
                           "out_dir")


def open_run_dir(out: Path, resume: bool, overwrite: bool) -> Path | None:
    """Apply the run-directory rule; returns the checkpoint to resume from, or None.

    A directory holding a previous run is only entered to continue it (``resume``) or to
    replace it (``overwrite``); ``resume`` needs a checkpoint. Raises :class:`SessionError`.
    """
    out = Path(out)
    check_run_dir(out, resume, overwrite)
    if resume:
        return out / CHECKPOINT
    if out.exists() and previous_run(out):
        for name in (CHECKPOINT, "curve.png"):
            (out / name).unlink(missing_ok=True)
    return None
