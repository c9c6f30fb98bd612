"""Actor-critic updates: one-step TD (5), DPG (7), imitation of MPC labels (6), MVE target."""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .networks import Actor, Critic, WorldModel
from .replay_buffer import Batch


@torch.no_grad()
def td_target(batch: Batch, actor_t: Actor, critic_t: Critic, gamma: float) -> torch.Tensor:
    """r + (1 - d) gamma Q'(s', mu'(s'))."""
    q_next = critic_t(batch.next_obs, actor_t(batch.next_obs))
    return batch.reward + (1.0 - batch.terminated) * gamma * q_next


@torch.no_grad()
def mve_target(batch: Batch, actor_t: Actor, critic_t: Critic, model: WorldModel,
               gamma: float, horizon: int) -> torch.Tensor:
    """Model-based value expansion: r + gamma [sum_k gamma^k r_hat_k + gamma^h Q'(s_h, mu'(s_h))].

    The imagined rollout starts at the real s' and follows mu'; a predicted termination (if the
    model has a termination head) stops both reward and bootstrap.
    """
    s = batch.next_obs
    alive = 1.0 - batch.terminated
    ret = torch.zeros_like(batch.reward)
    for k in range(horizon):
        a = actor_t(s)
        s, r, p_term = model.step(s, a)
        ret = ret + (gamma ** k) * alive * r
        if p_term is not None:
            alive = alive * (p_term < 0.5).float()
    ret = ret + (gamma ** horizon) * alive * critic_t(s, actor_t(s))
    return batch.reward + gamma * ret


def critic_step(critic: Critic, opt: torch.optim.Optimizer, batch: Batch,
                target: torch.Tensor) -> float:
    loss = F.mse_loss(critic(batch.obs, batch.action), target)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return loss.item()


def dpg_step(actor: Actor, critic: Critic, opt: torch.optim.Optimizer,
             obs: torch.Tensor) -> float:
    """Ascend Q(s, mu(s)) in the actor's parameters only: autograd.grad skips the critic's
    weight gradients that ``backward()`` would compute and the next critic step discards."""
    loss = -critic(obs, actor(obs)).mean()
    params = [p for p in actor.parameters() if p.requires_grad]
    for p, g in zip(params, torch.autograd.grad(loss, params)):
        p.grad = g
    opt.step()
    return loss.item()


def imitation_step(actor: Actor, opt: torch.optim.Optimizer, obs: torch.Tensor,
                   labels: torch.Tensor) -> float:
    """MSE between mu(s) and the planner's best first action."""
    loss = F.mse_loss(actor(obs), labels)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return loss.item()


def adam(params, lr: float) -> torch.optim.Optimizer:
    """Adam with the fused kernel where this torch build has one (CPU since 2.4): about 10 %
    off a DDPG update at 256x256 (bench/sb3_compare.py --speed)."""
    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(params, lr=lr)


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """theta' <- (1 - tau) theta' + tau theta, one foreach call for all tensors."""
    torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)
