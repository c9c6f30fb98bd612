"""SAC's updates for learner=sac: the soft TD target, the policy step, entropy tuning, and the
imitation of the planner's labels in stage 2.

SB3's SAC is the reference: a squashed Gaussian actor (``networks.GaussianActor``), twin soft
Q with a slow target copy (no target actor: the target's next action is drawn from the
online policy), automatic tuning of the entropy coefficient alpha towards the target entropy
-dim(A), starting at alpha 1. The critic loss and the soft target update are the DDPG
family's (``ddpg.critic_step``, ``ddpg.soft_update``).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from .networks import Critic, GaussianActor
from .replay_buffer import Batch

INITIAL_ALPHA = 1.0      # SB3's ent_coef="auto" starts at 1


def target_entropy(act_dim: int) -> float:
    """SB3's (and the SAC paper's) heuristic target entropy: -dim(A)."""
    return -float(act_dim)


def soft_backup(reward: torch.Tensor, terminated: torch.Tensor, q_next: torch.Tensor,
                log_prob_next: torch.Tensor, alpha: float, gamma: float) -> torch.Tensor:
    """r + (1 - d) gamma (Q'(s', a') - alpha log pi(a'|s')), Q' the smaller target head."""
    return reward + (1.0 - terminated) * gamma * (q_next - alpha * log_prob_next)


@torch.no_grad()
def soft_td_target(batch: Batch, actor: GaussianActor, critic_t: Critic, alpha: float,
                   gamma: float) -> torch.Tensor:
    """The soft one-step TD target with a' ~ pi(.|s') from the online actor (SAC's)."""
    a_next, log_prob_next = actor.sample(batch.next_obs)
    return soft_backup(batch.reward, batch.terminated,
                       critic_t.value(batch.next_obs, a_next), log_prob_next, alpha, gamma)


def policy_step(actor: GaussianActor, critic: Critic, opt: torch.optim.Optimizer,
                obs: torch.Tensor, alpha: float) -> tuple[float, torch.Tensor]:
    """Minimise E[alpha log pi(a|s) - min_i Q_i(s, a)], a ~ pi reparameterised, in the actor's
    parameters only (the critic's weight gradients are not computed, as in ``ddpg.dpg_step``).
    Returns the loss and the draws' log pi (detached) for the entropy step."""
    a, log_prob = actor.sample(obs)
    loss = (alpha * log_prob - critic.value(obs, a)).mean()
    params = [p for p in actor.parameters() if p.requires_grad]
    for p, g in zip(params, torch.autograd.grad(loss, params)):
        p.grad = g
    opt.step()
    return loss.item(), log_prob.detach()


def alpha_step(log_alpha: torch.Tensor, opt: torch.optim.Optimizer, log_prob: torch.Tensor,
               entropy_target: float) -> float:
    """One step on -log_alpha (log pi + target entropy): alpha grows while the policy's entropy
    (-E log pi) is below the target and shrinks while it is above (SB3's ent_coef loss)."""
    loss = -(log_alpha * (log_prob + entropy_target).detach()).mean()
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return loss.item()


def imitation_step(actor: GaussianActor, opt: torch.optim.Optimizer, obs: torch.Tensor,
                   labels: torch.Tensor) -> float:
    """MSE between the policy's mean action tanh(m(s)) (in the box) and the planner's best
    first action: the paper's eq. 6 on the action SAC acts with in evaluation.

    Not the labels' log-likelihood: that also fits the std to the spread of the labels, which
    comes from the planner's sampling (K sequences, a fresh draw every call), not from what
    SAC should explore; its gradient grows as 1 / std^2 as the std shrinks, and a label on the
    box's edge has no finite pre-tanh value. The std head gets no direct gradient here, so
    stage 2 explores with the spread stage 1 left (alpha is held, see Agent), and SAC's own
    loss takes it over again in stage 3 (or, with blend_horizon, as it enters the blend).
    """
    loss = F.mse_loss(actor(obs), labels)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return loss.item()
