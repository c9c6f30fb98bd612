"""The four function approximators of GT-Mb-Mf: actor mu, critic Q, dynamics f, reward r."""
from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn


def mlp(inp: int, out: int, hidden: list[int], act: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(inp, width), act()]
        inp = width
    layers.append(nn.Linear(inp, out))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Deterministic policy mu(s), squashed by tanh into the action box."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int],
                 act_low: torch.Tensor | list, act_high: torch.Tensor | list) -> None:
        super().__init__()
        self.net = mlp(obs_dim, act_dim, hidden)
        low = torch.as_tensor(act_low, dtype=torch.float32)
        high = torch.as_tensor(act_high, dtype=torch.float32)
        self.register_buffer("scale", (high - low) / 2)
        self.register_buffer("bias", (high + low) / 2)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs)) * self.scale + self.bias


class Critic(nn.Module):
    """Q(s, a), optionally with a second head for clipped double Q (TD3).

    ``forward`` is the first head (what the actor ascends); ``value`` is the smaller of the
    heads (what TD targets and the planner's terminal value bootstrap from, so an
    over-estimating head cannot inflate them); ``heads`` gives every head for the loss.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], twin: bool = False) -> None:
        super().__init__()
        self.net = mlp(obs_dim + act_dim, 1, hidden)
        self.net2 = mlp(obs_dim + act_dim, 1, hidden) if twin else None

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, act], -1)).squeeze(-1)

    def heads(self, obs: torch.Tensor, act: torch.Tensor) -> list[torch.Tensor]:
        x = torch.cat([obs, act], -1)
        nets = [self.net] if self.net2 is None else [self.net, self.net2]
        return [net(x).squeeze(-1) for net in nets]

    def value(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        if self.net2 is None:
            return self(obs, act)
        q1, q2 = self.heads(obs, act)
        return torch.minimum(q1, q2)


class StateValue:
    """V(s) = Q(s, mu(s)) from an actor and a critic (the smaller head of a twin critic): the
    bootstrap at the end of an imagined rollout, for the planner's score and the MVE target."""

    def __init__(self, actor: Actor, critic: Critic) -> None:
        self.actor, self.critic = actor, critic

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic.value(obs, self.actor(obs))


class Normalizer(nn.Module):
    """Fixed affine (x - mean) / std, refreshed from replay-buffer statistics.

    Buffers, not parameters: they travel in state_dict (checkpoints) but get no gradient.
    """

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def set(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        self.mean.copy_(mean)
        self.std.copy_(std.clamp_min(1e-6))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def inverse(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean


class ModelStep(NamedTuple):
    """One predicted transition, in environment units; ``p_term`` is None without a head."""

    next_obs: torch.Tensor
    reward: torch.Tensor
    p_term: torch.Tensor | None


class WorldModel(nn.Module):
    """Learned dynamics s' = s + f(s, a), reward r(s, a) and optional termination logit.

    Inputs are normalised with buffer statistics; the dynamics net predicts the normalised
    state delta, the reward net the normalised reward (the paper's MSE losses (3)-(4), taken in
    normalised units so every state dimension counts equally).
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int],
                 termination_head: bool = False) -> None:
        super().__init__()
        self.in_norm = Normalizer(obs_dim + act_dim)
        self.delta_norm = Normalizer(obs_dim)
        self.reward_norm = Normalizer(1)
        self.dynamics = mlp(obs_dim + act_dim, obs_dim, hidden)
        self.reward = mlp(obs_dim + act_dim, 1, hidden)
        self.termination = mlp(obs_dim + act_dim, 1, hidden) if termination_head else None

    def features(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.in_norm(torch.cat([obs, act], -1))

    def step(self, obs: torch.Tensor, act: torch.Tensor) -> ModelStep:
        """Next state, reward and P(terminated) from one shared input normalisation."""
        x = self.features(obs, act)
        return ModelStep(self._next_obs(obs, x), self._reward(x), self._p_term(x))

    def next_obs(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """The next state alone (a policy rollout that needs no reward)."""
        return self._next_obs(obs, self.features(obs, act))

    def _next_obs(self, obs: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        return obs + self.delta_norm.inverse(self.dynamics(x))

    def _reward(self, x: torch.Tensor) -> torch.Tensor:
        return self.reward_norm.inverse(self.reward(x)).squeeze(-1)

    def _p_term(self, x: torch.Tensor) -> torch.Tensor | None:
        if self.termination is None:
            return None
        return torch.sigmoid(self.termination(x)).squeeze(-1)
