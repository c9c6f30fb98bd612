"""Per-source episode bookkeeping for a learner fed by messages (no ROS here).

A transition stream can lose messages, restart (a sim restarted mid-episode) or be reset; this
turns it into the same ``observe / update / end_episode`` calls the in-process trainer makes,
and says what happened to each row.
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class SourceState:
    """What the learner knows about one sim (one namespace)."""

    ingested: int = 0            # training transitions put in the buffer
    last_seq: int | None = None
    lost: int = 0                # gaps in seq (reliable topics should show 0)
    open_episode: int | None = None
    open_eval: bool = False
    ep_return: float = 0.0
    ep_length: int = 0
    broken_episodes: int = 0     # episodes closed because the stream moved on (restart/reset)
    eval_returns: list = field(default_factory=list)


def check_sequence(src: SourceState, seq: int) -> str:
    """Classify a row by its seq: 'ok', 'gap' (messages lost) or 'restart' (seq went back)."""
    last, src.last_seq = src.last_seq, seq
    if last is None or seq == last + 1:
        return "ok"
    if seq <= last:
        return "restart"
    src.lost += seq - last - 1
    return "gap"
