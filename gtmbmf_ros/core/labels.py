"""The planner's recent imitation labels, for actor updates that do not plan themselves.

With ``plan_every`` > 1 one planner call serves several actor updates; fitting them all to
that one call's labels fits the same few states again and again. A pool of the most recent
(state, label) pairs lets each of those updates draw its own batch instead: every label is
still computed once, by the planner at the time it was added.
"""
from __future__ import annotations

import numpy as np
import torch


class LabelPool:
    """A ring buffer of the last ``capacity`` labelled states, on the device of the states."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int,
                 device: torch.device | str = "cpu") -> None:
        self.states = torch.zeros(capacity, obs_dim, device=device)
        self.labels = torch.zeros(capacity, act_dim, device=device)
        self.size = self.next = 0

    def __len__(self) -> int:
        return self.size

    def add(self, states: torch.Tensor, labels: torch.Tensor) -> None:
        cap, n = self.states.shape[0], states.shape[0]
        if n > cap:                       # only the newest cap rows survive anyway
            self.next = (self.next + n - cap) % cap
            states, labels, n = states[-cap:], labels[-cap:], cap
        idx = (self.next + torch.arange(n, device=self.states.device)) % cap
        self.states[idx], self.labels[idx] = states, labels
        self.next = (self.next + n) % cap
        self.size = min(cap, self.size + n)

    def sample(self, n: int, rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """``n`` distinct pairs at random (all of them while the pool holds fewer)."""
        if self.size <= n:
            return self.states[:self.size], self.labels[:self.size]
        idx = torch.as_tensor(rng.choice(self.size, n, replace=False), device=self.states.device)
        return self.states[idx], self.labels[idx]

    def state_dict(self) -> dict:
        return {"states": self.states[:self.size].clone(),
                "labels": self.labels[:self.size].clone(), "next": self.next}

    def load_state_dict(self, state: dict) -> None:
        n = min(state["states"].shape[0], self.states.shape[0])
        self.states[:n] = state["states"][:n].to(self.states.device)
        self.labels[:n] = state["labels"][:n].to(self.labels.device)
        self.size, self.next = n, int(state["next"]) % self.states.shape[0]
