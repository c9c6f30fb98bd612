"""Acting from received actor weights: what the ROS policy node runs, without ROS.

The learner ships the actor as plain arrays plus metadata (shape, bounds, exploration noise,
whether stage 1's random phase is still on, ``gaussian`` for SAC's actor); this rebuilds the
actor and acts like ``Agent.act``: uniform random actions in the random phase; exploring,
mu(s) plus Gaussian noise (ddpg) or a draw from pi(.|s) (sac); in evaluation the
deterministic action (mu(s), or pi's mean).
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import torch

from .networks import Actor, GaussianActor


def actor_meta(agent) -> dict[str, Any]:
    """What a remote policy needs to rebuild and use the agent's actor."""
    return {"obs_dim": agent.obs_dim, "act_dim": agent.act_dim,
            "hidden": np.asarray(agent.cfg.model.actor_hidden, np.int64),
            "act_low": agent.low.numpy().astype(np.float64),
            "act_high": agent.high.numpy().astype(np.float64),
            "noise": float(agent.cfg.learn.exploration_noise),
            "random_phase": int(agent.random_phase()),
            # only for SAC: a ddpg actor's message stays what it was
            **({"gaussian": 1} if getattr(agent, "sac", False) else {})}


class RemotePolicy:
    """The latest actor received, or uniform random actions until one arrives."""

    def __init__(self, act_low: np.ndarray, act_high: np.ndarray, seed: int = 0) -> None:
        self.low = np.asarray(act_low, np.float64)
        self.high = np.asarray(act_high, np.float64)
        self.rng = np.random.default_rng(seed)
        self.actor: Actor | None = None
        self.meta: dict[str, Any] = {"noise": 0.1, "random_phase": 1}
        self.version = -1

    def load(self, version: int, meta: Mapping[str, Any],
             state: Mapping[str, np.ndarray]) -> None:
        """Install new weights; raises ValueError if they do not fit this environment."""
        hidden = [int(h) for h in np.asarray(meta["hidden"]).reshape(-1)]
        low, high = np.asarray(meta["act_low"]), np.asarray(meta["act_high"])
        if low.shape != self.low.shape:
            raise ValueError(f"actor for {low.size} actions, env has {self.low.size}")
        gaussian = int(meta.get("gaussian", 0))
        if gaussian not in (0, 1):
            raise ValueError(f"actor head gaussian={gaussian!r}: only 0 (mu) and 1 (SAC)")
        cls = GaussianActor if gaussian else Actor
        actor = cls(int(meta["obs_dim"]), int(meta["act_dim"]), hidden, low, high)
        tensors = {k: torch.as_tensor(np.asarray(v, np.float32)) for k, v in state.items()}
        try:
            actor.load_state_dict(tensors)   # strict: names and shapes must match
        except RuntimeError as exc:
            kind = "SAC (Gaussian)" if gaussian else "deterministic"
            raise ValueError(f"weights do not fit a {kind} actor of this shape: "
                             f"{str(exc).splitlines()[-1].strip()}") from None
        self.actor, self.meta, self.version = actor, dict(meta), int(version)

    @torch.no_grad()
    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        if self.actor is None or (explore and int(self.meta.get("random_phase", 0))):
            return self.rng.uniform(self.low, self.high)
        s = torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0)
        if explore and isinstance(self.actor, GaussianActor):
            eps = torch.as_tensor(self.rng.standard_normal((1, self.actor.act_dim)),
                                  dtype=torch.float32)
            return np.clip(self.actor.sample(s, eps)[0][0].numpy(), self.low, self.high)
        a = self.actor(s)[0].numpy()
        if explore:
            half = (self.high - self.low) / 2
            a = a + self.rng.normal(0.0, float(self.meta["noise"]), a.shape) * half
        return np.clip(a, self.low, self.high)
