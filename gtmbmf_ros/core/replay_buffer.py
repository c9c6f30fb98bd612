"""Typed ring-buffer replay memory with the running statistics the world model normalises by."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np
import torch


@dataclass
class Batch:
    """A minibatch as float32 tensors; ``terminated`` is 1.0 where the episode truly ended."""

    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor


class RunningStats:
    """Sum and sum of squares in float64: exact mean/std of everything ever added."""

    def __init__(self, dim: int) -> None:
        self.n = 0
        self.sum = np.zeros(dim)
        self.sumsq = np.zeros(dim)

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.sum.shape[0])
        self.n += x.shape[0]
        self.sum += x.sum(0)
        self.sumsq += (x * x).sum(0)

    def mean_std(self) -> tuple[torch.Tensor, torch.Tensor]:
        n = max(self.n, 1)
        mean = self.sum / n
        var = np.maximum(self.sumsq / n - mean * mean, 0.0)
        # host tensors: the model's normalisers copy them onto its device
        return (torch.as_tensor(mean, dtype=torch.float32, device="cpu"),
                torch.as_tensor(np.sqrt(var), dtype=torch.float32, device="cpu"))

    def state_dict(self) -> dict:
        return {"n": self.n, "sum": torch.from_numpy(self.sum.copy()),
                "sumsq": torch.from_numpy(self.sumsq.copy())}

    def load_state_dict(self, state: dict) -> None:
        self.n = int(state["n"])
        self.sum = state["sum"].numpy().astype(np.float64).copy()
        self.sumsq = state["sumsq"].numpy().astype(np.float64).copy()


FIELDS = ("obs", "action", "reward", "next_obs", "terminated", "truncated", "episode")


class ReplayBuffer:
    """Fixed-capacity FIFO of (s, a, r, s', terminated, truncated, episode) transitions."""

    def __init__(self, obs_dim: int, act_dim: int, capacity: int) -> None:
        self.capacity = capacity
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.action = np.zeros((capacity, act_dim), np.float32)
        self.reward = np.zeros(capacity, np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.truncated = np.zeros(capacity, np.float32)
        self.episode = np.zeros(capacity, np.int64)
        self.pos = 0
        self.size = 0
        self.added = 0
        self._stats = {"in_stats": RunningStats(obs_dim + act_dim),
                       "delta_stats": RunningStats(obs_dim), "reward_stats": RunningStats(1)}
        self._counted = 0          # transitions already in the statistics (``added`` counts all)

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray,
            terminated: bool, truncated: bool, episode: int = 0) -> None:
        if self.added - self._counted >= self.capacity:   # the oldest uncounted row goes next
            self._count()
        i = self.pos
        self.obs[i] = obs
        self.action[i] = action
        self.reward[i] = reward
        self.next_obs[i] = next_obs
        self.terminated[i] = float(terminated)
        self.truncated[i] = float(truncated)
        self.episode[i] = episode
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self.added += 1

    # The world model's normalisers: exact statistics of everything ever added, brought up to
    # date in one vectorised pass when read, so a DDPG-only run (which never reads them) pays
    # nothing per step.
    def _count(self) -> None:
        n = self.added - self._counted
        if n <= 0:
            return
        idx = (self.pos - n + np.arange(n)) % self.capacity
        for name, x in self._stat_inputs(idx).items():
            self._stats[name].add(x)
        self._counted = self.added

    def _stat_inputs(self, idx: np.ndarray) -> dict[str, np.ndarray]:
        """What each normaliser counts for the rows at ring positions ``idx``."""
        obs, nxt = self.obs[idx], self.next_obs[idx]
        return {"in_stats": np.concatenate([obs, self.action[idx]], axis=1),
                "delta_stats": nxt - obs, "reward_stats": self.reward[idx]}

    def stats(self, name: str) -> RunningStats:
        self._count()
        return self._stats[name]

    @property
    def in_stats(self) -> RunningStats:
        return self.stats("in_stats")

    @property
    def delta_stats(self) -> RunningStats:
        return self.stats("delta_stats")

    @property
    def reward_stats(self) -> RunningStats:
        return self.stats("reward_stats")

    def sample(self, batch_size: int, rng: np.random.Generator,
               device: torch.device | str | None = None) -> Batch:
        """A uniform minibatch (indices drawn from ``rng`` on the host, whatever the device).

        Off the CPU the rows are gathered on the host into one block and copied in a single
        transfer: a minibatch is a few kB to a few hundred kB, so one copy per sample costs
        less than keeping a second, device-side buffer in step with every ``add``.
        """
        idx = rng.integers(0, self.size, size=batch_size)
        fields = (self.obs[idx], self.action[idx], self.reward[idx], self.next_obs[idx],
                  self.terminated[idx])
        if device is None or torch.device(device).type == "cpu":
            return Batch(*(torch.from_numpy(f) for f in fields))
        return Batch(*to_device(fields, device))

    def ordered(self) -> dict[str, np.ndarray]:
        """All held transitions, oldest first (for tests, bags and checkpoints)."""
        order = (np.arange(self.size) + (self.pos if self.size == self.capacity else 0)) \
            % self.capacity
        return {name: getattr(self, name)[order] for name in FIELDS}

    def state_dict(self, exclude: Iterable[int] = ()) -> dict:
        """Rows oldest first, counters and statistics. ``exclude``: row numbers (the value of
        ``added`` when each was added) to leave out as if they had never been added; rows
        already overwritten by the ring are left out of the data anyway."""
        data = self.ordered()
        stats = {k: self.stats(k).state_dict() for k in self._stats}
        exclude = {int(i) for i in exclude}
        first = self.added - self.size                  # row number of the oldest held row
        held = sorted(i - first for i in exclude if first <= i < self.added)
        if held:
            pos = (np.asarray(held) + (self.pos if self.size == self.capacity else 0)) \
                % self.capacity
            for k, x in self._stat_inputs(pos).items():
                x = np.asarray(x, np.float64).reshape(len(held), -1)
                stats[k] = {"n": stats[k]["n"] - len(held),
                            "sum": stats[k]["sum"] - torch.from_numpy(x.sum(0)),
                            "sumsq": stats[k]["sumsq"] - torch.from_numpy((x * x).sum(0))}
            keep = np.ones(self.size, bool)
            keep[held] = False
            data = {name: v[keep] for name, v in data.items()}
        return {"data": {name: torch.from_numpy(np.ascontiguousarray(v))
                         for name, v in data.items()},
                "added": self.added - len(exclude), "capacity": self.capacity,
                "stats": stats}

    def load_state_dict(self, state: dict) -> None:
        n = state["data"]["obs"].shape[0]
        if n > self.capacity:
            raise ValueError(f"checkpoint buffer holds {n} > capacity {self.capacity}")
        for name in FIELDS:
            getattr(self, name)[:n] = state["data"][name].numpy()
        self.size, self.pos, self.added = n, n % self.capacity, int(state["added"])
        for k, v in state["stats"].items():
            self._stats[k].load_state_dict(v)
        self._counted = self.added


def to_device(arrays: tuple[np.ndarray, ...], device: torch.device | str
              ) -> list[torch.Tensor]:
    """float32 host arrays as tensors on ``device``, in one host-to-device copy."""
    block = torch.from_numpy(np.concatenate([a.reshape(-1) for a in arrays]))
    flat = block.to(device).split([a.size for a in arrays])
    return [t.view(a.shape) for t, a in zip(flat, arrays)]
