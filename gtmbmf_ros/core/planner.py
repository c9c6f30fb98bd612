"""Random-shooting MPC with the target value as terminal reward (the paper's problem (2)).

The planner scores K sampled action sequences of horizon H for a whole batch of start states
in one chain of tensor ops (the only Python loop runs over the H time steps):

    score = sum_{t<H} gamma^t r_hat(s_t, a_t) + gamma^H Q'(s_H, mu'(s_H))

and returns the first action of the best sequence for each start state.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from .networks import Actor, Critic, WorldModel


@dataclass
class Plan:
    """Planner output for B start states; ``scores`` is [B, K], ``sequences`` [B, K, H, A]."""

    action: torch.Tensor
    best_score: torch.Tensor
    scores: torch.Tensor | None = None
    sequences: torch.Tensor | None = None


def sample_sequences(batch: int, k: int, horizon: int, low: torch.Tensor, high: torch.Tensor,
                     generator: torch.Generator | None = None) -> torch.Tensor:
    """Uniform action sequences in the action box, shape [B, K, H, A]."""
    u = torch.rand(batch, k, horizon, low.shape[0], generator=generator, device=low.device)
    return low + u * (high - low)


@torch.no_grad()
def score_sequences(states: torch.Tensor, sequences: torch.Tensor, model: WorldModel,
                    actor_t: Actor, critic_t: Critic, gamma: float,
                    terminal_value: bool = True) -> torch.Tensor:
    """Scores [B, K] of action sequences [B, K, H, A] rolled out from states [B, S]."""
    b, k, horizon, a_dim = sequences.shape
    s = states.unsqueeze(1).expand(b, k, states.shape[-1]).reshape(b * k, -1)
    acts = sequences.reshape(b * k, horizon, a_dim)
    score = torch.zeros(b * k, device=states.device)
    alive = torch.ones(b * k, device=states.device)
    for t in range(horizon):
        s, r, p_term = model.step(s, acts[:, t])
        score = score + (gamma ** t) * alive * r
        if p_term is not None:
            alive = alive * (p_term < 0.5).float()
    if terminal_value:
        score = score + (gamma ** horizon) * alive * critic_t.value(s, actor_t(s))
    return score.view(b, k)


@torch.no_grad()
def policy_sequence(states: torch.Tensor, horizon: int, model: WorldModel,
                    actor_t: Actor) -> torch.Tensor:
    """The target actor's own open-loop rollout under the model, shape [B, 1, H, A]."""
    s, acts = states, []
    for _ in range(horizon):
        a = actor_t(s)
        acts.append(a)
        s, _, _ = model.step(s, a)
    return torch.stack(acts, 1).unsqueeze(1)


def perturb_sequence(base: torch.Tensor, k: int, noise: float, low: torch.Tensor,
                     high: torch.Tensor, generator: torch.Generator | None = None
                     ) -> torch.Tensor:
    """K Gaussian perturbations of a base sequence [B, 1, H, A], clipped to the action box.

    ``noise`` is the std as a fraction of the half action range; sample 0 is the base itself.
    """
    b, _, horizon, a_dim = base.shape
    eps = torch.randn(b, k, horizon, a_dim, generator=generator, device=base.device) \
        * (noise * (high - low) / 2)
    eps[:, 0] = 0.0
    return torch.maximum(torch.minimum(base + eps, high), low)


@torch.no_grad()
def plan(states: torch.Tensor, horizon: int, num_samples: int, model: WorldModel,
         actor: Actor, actor_t: Actor, critic_t: Critic, gamma: float,
         low: torch.Tensor, high: torch.Tensor, terminal_value: bool = True,
         include_policy: bool = False, generator: torch.Generator | None = None,
         keep_samples: bool = False, sampling: str = "uniform",
         noise: float = 0.3) -> Plan:
    """Best first action per start state. H = 0 returns mu(s) exactly (plain DDPG).

    ``sampling="uniform"`` is the paper's random shooting (K uniform sequences, the policy's
    own rollout added as sample 0 when ``include_policy``); ``"policy"`` samples K Gaussian
    perturbations (std ``noise``) of the online actor's model rollout, sample 0 unperturbed, so
    each label is a local improvement of mu itself (centring on the lagging mu' would pull mu
    back towards mu'); ``"mixed"``: half of K such perturbations, half uniform sequences.
    """
    if horizon == 0:
        return Plan(actor(states), torch.full((states.shape[0],), float("nan"),
                                              device=states.device))
    if sampling in ("policy", "mixed"):
        local = num_samples if sampling == "policy" else max(1, num_samples // 2)
        seqs = perturb_sequence(policy_sequence(states, horizon, model, actor), local,
                                noise, low, high, generator)
        if local < num_samples:
            seqs = torch.cat([seqs, sample_sequences(states.shape[0], num_samples - local,
                                                     horizon, low, high, generator)], 1)
    elif sampling == "uniform":
        seqs = sample_sequences(states.shape[0], num_samples, horizon, low, high, generator)
        if include_policy:
            seqs[:, :1] = policy_sequence(states, horizon, model, actor_t)
    else:
        raise ValueError(f"unknown planner sampling {sampling!r}")
    scores = score_sequences(states, seqs, model, actor_t, critic_t, gamma, terminal_value)
    best_score, best = scores.max(1)
    action = seqs[torch.arange(states.shape[0], device=states.device), best, 0]
    return Plan(action, best_score, scores if keep_samples else None,
                seqs if keep_samples else None)
