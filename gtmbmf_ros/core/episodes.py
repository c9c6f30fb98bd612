"""Which episode runs next, train or eval, with which reset seed.

The in-process trainer's protocol, as a pure object so the ROS sim node runs exactly the same
episodes: an evaluation block first, then training episodes with reset seed ``seed + n``, an
evaluation block of ``eval_episodes`` after every ``eval_every`` training episodes (reset
seeds ``seed + EVAL_SEED_OFFSET + i``, the same every block), and the end after
``total_steps`` training steps (the last episode is cut there, then evaluated if due).
"""
from __future__ import annotations

from dataclasses import dataclass

from .config import TrainerConfig

EVAL_SEED_OFFSET = 1_000_000


@dataclass
class Episode:
    eval: bool
    index: int          # training episode number, or eval block number for eval episodes
    seed: int


class EpisodePlan:
    def __init__(self, tc: TrainerConfig) -> None:
        self.tc = tc
        self.train_episodes = 0
        self.train_steps = 0
        self.eval_blocks = 0
        self._eval_left = tc.eval_episodes if tc.eval_every else 0

    def steps_left(self) -> int:
        return max(self.tc.total_steps - self.train_steps, 0)

    @property
    def eval_due(self) -> bool:
        """An evaluation block (or the rest of one) comes before the next training episode."""
        return self._eval_left > 0

    def next(self) -> Episode | None:
        """The episode to run now, or None when the run is over."""
        if self._eval_left:
            i = self.tc.eval_episodes - self._eval_left
            return Episode(True, self.eval_blocks, self.tc.seed + EVAL_SEED_OFFSET + i)
        if self.train_steps >= self.tc.total_steps:
            return None
        return Episode(False, self.train_episodes, self.tc.seed + self.train_episodes)

    def done(self, episode: Episode, steps: int) -> bool:
        """Record a finished episode; True when it closed an evaluation block."""
        if episode.eval:
            self._eval_left = max(self._eval_left - 1, 0)
            if self._eval_left == 0:
                self.eval_blocks += 1
                return True
            return False
        self.train_episodes += 1
        self.train_steps += steps
        every = self.tc.eval_every
        if every and self.train_episodes % every == 0:
            self._eval_left = self.tc.eval_episodes
        return False

    def resume(self, train_episodes: int, train_steps: int, eval_due: bool) -> None:
        """Continue a run someone else counted (a restarted sim adopting the learner's counts):
        that many training episodes and steps done, an evaluation block pending or not."""
        self.train_episodes, self.train_steps = int(train_episodes), int(train_steps)
        self._eval_left = self.tc.eval_episodes if (eval_due and self.tc.eval_every) else 0

    def skip_pending_eval(self) -> None:
        """Forget an expected evaluation block (its source went on training without it)."""
        self._eval_left = 0

    # A checkpoint is taken between episodes, so a block in progress is saved as pending in
    # full: its episodes are run again from the first one.
    def state_dict(self) -> dict:
        return {"train_episodes": self.train_episodes, "train_steps": self.train_steps,
                "eval_blocks": self.eval_blocks, "eval_due": int(self.eval_due)}

    def load_state_dict(self, state: dict) -> None:
        self.train_episodes = int(state["train_episodes"])
        self.train_steps = int(state["train_steps"])
        self.eval_blocks = int(state.get("eval_blocks", 0))
        self._eval_left = (self.tc.eval_episodes
                           if state.get("eval_due") and self.tc.eval_every else 0)
