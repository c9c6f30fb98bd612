"""Actor-critic updates: one-step TD (5), DPG (7), imitation of MPC labels (6), MVE target."""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .networks import Actor, Critic, StateValue, WorldModel
from .replay_buffer import Batch
from .rollout import imagined_return


@torch.no_grad()
def smoothed_action(actor_t: Actor, obs: torch.Tensor, noise: float) -> torch.Tensor:
    """mu'(s), plus TD3's target policy smoothing when ``noise`` > 0: Gaussian noise of std
    ``noise`` x the half action range, clipped at 2.5 std (TD3's 0.2 / 0.5), kept in the box."""
    a = actor_t(obs)
    if noise <= 0:
        return a
    eps = (torch.randn_like(a) * noise).clamp(-2.5 * noise, 2.5 * noise) * actor_t.scale
    return torch.clamp(a + eps, actor_t.bias - actor_t.scale, actor_t.bias + actor_t.scale)


@torch.no_grad()
def td_target(batch: Batch, actor_t: Actor, critic_t: Critic, gamma: float,
              noise: float = 0.0) -> torch.Tensor:
    """r + (1 - d) gamma Q'(s', mu'(s')); Q' is the smaller head with a twin critic."""
    q_next = critic_t.value(batch.next_obs, smoothed_action(actor_t, batch.next_obs, noise))
    return batch.reward + (1.0 - batch.terminated) * gamma * q_next


@torch.no_grad()
def mve_target(batch: Batch, actor_t: Actor, critic_t: Critic, model: WorldModel,
               gamma: float, horizon: int) -> torch.Tensor:
    """Model-based value expansion: r + gamma [sum_k gamma^k r_hat_k + gamma^h Q'(s_h, mu'(s_h))].

    The imagined rollout starts at the real s' and follows mu'; a real termination masks the
    whole expansion, a predicted one (termination head) stops both reward and bootstrap.
    """
    ret = imagined_return(model, batch.next_obs, gamma, horizon, policy=actor_t,
                          value=StateValue(actor_t, critic_t), alive=1.0 - batch.terminated)
    return batch.reward + gamma * ret


def critic_step(critic: Critic, opt: torch.optim.Optimizer, batch: Batch,
                target: torch.Tensor) -> float:
    """Regress every critic head on the same target (the sum of their MSEs)."""
    qs = critic.heads(batch.obs, batch.action)
    loss = F.mse_loss(qs[0], target)
    for q in qs[1:]:
        loss = loss + F.mse_loss(q, target)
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
