"""Per-source stream bookkeeping for a learning session (no ROS here).

A transition stream can lose messages, restart (a sim restarted mid-episode) or be reset; this
holds what the session knows about one stream, and classifies each row by its sequence number.
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class SourceState:
    """What the session knows about one source's stream (one sim, or the trainer's env)."""

    ingested: int = 0            # training transitions put in the buffer
    last_seq: int | None = None
    lost: int = 0                # gaps in seq (reliable topics should show 0)
    restarts: int = 0            # times seq went back (the sim restarted)
    broken_episodes: int = 0     # episodes closed because the stream moved on (restart/reset)
    past_budget: int = 0         # training rows that came after the budget was booked
    open_episode: int | None = None
    open_eval: bool = False
    ep_return: float = 0.0
    ep_length: int = 0
    # buffer row numbers (ReplayBuffer.added at insertion) of the open training episode: a
    # checkpoint leaves them out, so it only ever holds whole episodes
    open_rows: list = field(default_factory=list)
    eval_returns: list = field(default_factory=list)

    def close_episode(self) -> None:
        self.open_episode, self.open_eval = None, False
        self.ep_return, self.ep_length = 0.0, 0
        self.open_rows = []


def check_sequence(src: SourceState, seq: int) -> str:
    """Classify a row by its seq: 'ok', 'gap' (messages lost) or 'restart' (seq went back)."""
    last, src.last_seq = src.last_seq, seq
    if last is None or seq == last + 1:
        return "ok"
    if seq <= last:
        return "restart"
    src.lost += seq - last - 1
    return "gap"
