"""The named records of the learning session's API (core/session.py): what goes in, what
comes out."""
from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any, Callable, Mapping, NamedTuple, Protocol

import numpy as np

DEFAULT_SOURCE = ""          # the trainer's env, or the learner's own namespace


def source_key(name: str) -> str:
    """How a source is named in checkpoints and messages ('.': this node's own namespace)."""
    return name or "."


class EnvSpaces(NamedTuple):
    obs_dim: int
    act_dim: int
    low: np.ndarray
    high: np.ndarray


def env_spaces(env) -> EnvSpaces:
    return EnvSpaces(env.observation_space.shape[0], env.action_space.shape[0],
                     env.action_space.low.astype(np.float32),
                     env.action_space.high.astype(np.float32))


@dataclass(frozen=True)
class Transition:
    """One env step of a source. ``episode`` is the source's episode index (training episode
    number; for evaluation episodes the block number), ``step`` the step of ``obs`` in it,
    ``seq`` the source's message counter (None: no stream to check, the trainer's env)."""

    obs: np.ndarray
    action: np.ndarray
    reward: float
    next_obs: np.ndarray
    terminated: bool
    truncated: bool
    episode: int
    step: int
    eval: bool = False
    seq: int | None = None

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated

    @classmethod
    def from_wire(cls, v: Mapping[str, Any]) -> Transition:
        """From a decoded ``transition`` message (wire/schema)."""
        return cls(v["obs"], v["action"], float(v["reward"]), v["next_obs"],
                   bool(v["terminated"]), bool(v["truncated"]), int(v["episode"]),
                   int(v["step"]), bool(v["eval"]), int(v["seq"]))


@dataclass(frozen=True)
class SourceProgress:
    """learner_progress for one source: its training budget as the session counts it, the
    open training episode counted as if it had just ended (what a restarted sim does)."""

    ingested: int
    episode: int            # the schedule's episode count (all sources)
    train_episodes: int
    train_steps: int
    eval_due: bool


@dataclass(frozen=True)
class ActorWeights:
    version: int
    meta: dict
    state: dict             # name -> float32 numpy array (a copy)


@dataclass
class Due:
    """What the caller should do after a session call."""

    source: str | None = None
    weights: bool = False                 # publish Session.actor_weights()
    progress: SourceProgress | None = None   # publish this source's learner_progress
    checkpoint: dict | None = None        # write with Session.save (outside any lock)
    schedule_changed: bool = False        # stage or H changed (mirror them)
    episode: dict | None = None           # the episodes.csv row just written
    evaluation: dict | None = None        # the evals.csv row just written
    report: str | None = None             # the periodic progress line
    finished: bool = False                # every source has done its budget and last eval


class Log(Protocol):
    def info(self, msg: str) -> Any: ...
    def warning(self, msg: str) -> Any: ...
    def error(self, msg: str) -> Any: ...


class PrintLog:
    """Info to stdout (unless quiet), warnings and errors to stderr."""

    def __init__(self, quiet: bool = False, write: Callable[[str], Any] | None = None):
        self.quiet, self.write = quiet, write or print

    def info(self, msg: str) -> None:
        if not self.quiet:
            self.write(msg)

    def warning(self, msg: str) -> None:
        print(f"warning: {msg}", file=sys.stderr, flush=True)

    def error(self, msg: str) -> None:
        print(f"error: {msg}", file=sys.stderr, flush=True)
