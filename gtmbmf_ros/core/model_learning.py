"""Supervised learning of the world model (the paper's losses (3) and (4))."""
from __future__ import annotations

import torch
import torch.nn.functional as F

from .networks import WorldModel
from .replay_buffer import Batch, ReplayBuffer


def refresh_normalizers(model: WorldModel, buffer: ReplayBuffer) -> None:
    """Copy the buffer's running statistics into the model's normalisers."""
    model.in_norm.set(*buffer.in_stats.mean_std())
    model.delta_norm.set(*buffer.delta_stats.mean_std())
    model.reward_norm.set(*buffer.reward_stats.mean_std())


def model_step(model: WorldModel, opt: torch.optim.Optimizer, batch: Batch) -> dict[str, float]:
    """One MSE step on normalised delta and reward targets (+ BCE on termination)."""
    x = model.features(batch.obs, batch.action)
    delta_target = model.delta_norm(batch.next_obs - batch.obs)
    reward_target = model.reward_norm(batch.reward.unsqueeze(-1))
    dyn_loss = F.mse_loss(model.dynamics(x), delta_target)
    rew_loss = F.mse_loss(model.reward(x), reward_target)
    loss = dyn_loss + rew_loss
    out = {"dynamics_loss": dyn_loss.item(), "reward_loss": rew_loss.item()}
    if model.termination is not None:
        term_loss = F.binary_cross_entropy_with_logits(model.termination(x).squeeze(-1),
                                                       batch.terminated)
        loss = loss + term_loss
        out["termination_loss"] = term_loss.item()
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return out
