"""The episode router's records: what it queues, what it holds per episode."""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
    from .bagfile import EpisodeBag


class EpisodeKey(NamedTuple):
    """Identity of one episode of the run, ordered as the episodes started.

    ``start_seq`` = seq - step of its observations/transitions (the seq of its step-0
    observation: unique per sim process, as the sim's seq is never reset); ``generation``
    counts sim restarts (seq starts over)."""

    generation: int
    start_seq: int


class EpisodeStart(NamedTuple):
    """Publisher time of an episode's first observation/transition (sorted for bisect)."""

    src_ns: int
    key: EpisodeKey


class Received(NamedTuple):
    """One message as taken from DDS, waiting in the queue to be routed."""

    wall: int                   # monotonic arrival time
    topic: str
    raw: bytes                  # CDR as published
    src_ns: int                 # publisher's source timestamp
    recv_ns: int                # receive time (system clock)
    key: EpisodeKey | None      # the episode it names itself (observation / transition)


class Stamped(NamedTuple):
    """A routed message with its log time, waiting for its episode's bag to open."""

    topic: str
    log_ns: int
    raw: bytes


class Latched(NamedTuple):
    """The latest message of a transient-local topic (e.g. actor_weights)."""

    src_ns: int
    raw: bytes


@dataclass(eq=False)
class EpisodeSlot:
    """Book-keeping for one episode of the run (small once its bag is closed)."""

    key: EpisodeKey
    index: int                  # the sim's `episode` field (eval: the block number)
    eval: bool | None           # None until a message says train or eval
    bag: "EpisodeBag | None" = None
    pending: list[Stamped] = field(default_factory=list)   # before the bag can be named
    start_src: int | None = None                # publisher time of its first message
    end_wall: int | None = None                 # monotonic ns of the first end evidence
    terminal: dict | None = None                # scalar fields of its terminal transition
    summary: dict | None = None                 # scalar fields of its `episode` summary
    steps: int = 0                              # transitions seen
    step_set: set = field(default_factory=set)
    late: Counter = field(default_factory=Counter)     # per topic, routed here late
    closed: bool = False
    dims: dict = field(default_factory=dict)    # obs_dim / act_dim from its transitions
    first_log: int | None = None                # earliest log time written
