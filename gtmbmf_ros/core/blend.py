"""A gradual actor objective for stage 2 (``blend_horizon``, beyond the paper).

The paper's actor imitates the planner's labels by MSE down to H = 1 and switches to DDPG's
gradient at H = 0. On the pendulum the labels get worse as H falls (docs/results.md, "A stable
imitation stage": truly worse than mu(s) on 13-20 % of states at H 10, 30-58 % at H 1, while a
step along the critic's dQ/da is worse on 6-14 %), and runs fall back in the last imitation
episodes and right after the switch. Blending moves the actor's loss from one teacher to the
other as H falls:

    loss = w * mean(((mu(s_l) - label) / half)^2) + (1 - w) * DPG_SCALE * L_mf / mean|Q|,
    w = min(1, H / blend_horizon)

with ``L_mf`` the learner's own actor loss on the minibatch (ddpg: -Q(s, mu(s)); sac:
alpha log pi(a|s) - min Q(s, a), a ~ pi), divided by the batch's mean |Q| (detached) so the
trade-off does not depend on the task's reward scale, and actions measured in half action
ranges: TD3+BC's normalisation (Fujimoto and Gu, 2021), whose weight 2.5 is DPG_SCALE. At
H >= blend_horizon it is imitation alone (the paper's loss up to the constant scale of the
actions), at H = 0 the learner's own loss. Stage 3 after a blended stage 2 keeps that H = 0
form (``normalised_step``): the plain loss would be DPG_SCALE / mean|Q| times smaller than
the one Adam's statistics were built on (about 1/80 on the pendulum), and with Adam's slow
second moment a sudden 80x larger gradient means steps several times the learning rate for
hundreds of updates.
"""
from __future__ import annotations

from typing import Callable

import torch
import torch.nn.functional as F

DPG_SCALE = 2.5     # TD3+BC's alpha: the model-free term's weight against the action MSE


def blend_weight(horizon: int, blend_horizon: int) -> float:
    """The imitation term's weight w at the live horizon (1: imitation only)."""
    if blend_horizon <= 0:
        return 1.0
    return min(1.0, max(0, horizon) / blend_horizon)


def q_filter(actor: torch.nn.Module, q_value: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
             states: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """1.0 for the rows whose label the critic rates above the actor's own action,
    Q(s, label) > Q(s, mu(s)), else 0.0 (Nair et al., 2018, "Overcoming exploration in
    reinforcement learning with demonstrations"): a planner label worse than what the actor
    already does, by the critic that also scores the planner's terminal state, is not
    imitated."""
    with torch.no_grad():
        return (q_value(states, labels) > q_value(states, actor(states))).float().view(-1)


def blended_step(actor: torch.nn.Module, opt: torch.optim.Optimizer,
                 label_states: torch.Tensor, labels: torch.Tensor, half: torch.Tensor,
                 weight: float,
                 model_free: Callable[[], tuple[torch.Tensor, torch.Tensor]],
                 keep: torch.Tensor | None = None) -> dict[str, float]:
    """One actor step on the blended loss, in the actor's parameters only (no critic weight
    gradients, as in ``ddpg.dpg_step``). ``model_free()`` returns (the learner's actor loss,
    the Q values it was computed from), both carrying gradients to the actor; it is not called
    at weight 1. ``keep`` (``q_filter``): a 0/1 weight per label row; the imitation term is
    the mean over all rows of the kept rows' errors, so it fades as fewer labels are kept.
    Returns the raw imitation MSE (the paper's loss, comparable across objectives) and, when
    it was computed, the model-free loss."""
    mu = actor(label_states)
    out = {"imitation_loss": F.mse_loss(mu.detach(), labels).item()}
    rows = ((mu - labels) / half).pow(2).mean(dim=1)
    if keep is not None:
        rows = rows * keep
        out["labels_kept"] = keep.mean().item()
    loss = weight * rows.mean()
    if weight < 1.0:
        mf_loss, q = model_free()
        loss = loss + (1.0 - weight) * normalised(mf_loss, q)
        out["actor_loss"] = mf_loss.item()
    _actor_step(actor, opt, loss)
    return out


def normalised(mf_loss: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """The model-free term at full weight: DPG_SCALE x the learner's loss over the batch's
    mean |Q| (detached: a scale, not something to optimise)."""
    return DPG_SCALE * mf_loss / q.abs().mean().detach().clamp_min(1e-6)


def normalised_step(actor: torch.nn.Module, opt: torch.optim.Optimizer,
                    mf_loss: torch.Tensor, q: torch.Tensor) -> float:
    """Stage 3's actor step after a blended stage 2: the blend at w = 0, so the loss's scale
    carries on from stage 2's last episodes. Returns the learner's plain loss."""
    _actor_step(actor, opt, normalised(mf_loss, q))
    return mf_loss.item()


def _actor_step(actor: torch.nn.Module, opt: torch.optim.Optimizer, loss: torch.Tensor) -> None:
    """Step the actor's parameters only: autograd.grad skips the critic's weight gradients."""
    params = [p for p in actor.parameters() if p.requires_grad]
    for p, g in zip(params, torch.autograd.grad(loss, params)):
        p.grad = g
    opt.step()
