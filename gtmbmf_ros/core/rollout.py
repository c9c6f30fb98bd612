"""Imagined rollouts under the learned world model: the one return estimate that the planner's
score and the MVE critic target share.

    G(s_0) = sum_{t<H} gamma^t alive_t r_hat(s_t, a_t) + gamma^H alive_H V(s_H)

``alive_t`` drops to 0 after a predicted termination (a model with a termination head), so a
rollout that "fell" collects neither reward nor bootstrap afterwards. The actions come either
from a fixed open-loop sequence (the planner's samples) or from a policy evaluated on the
imagined states (MVE's mu'). Everything created here lives on the device of the start states.
"""
from __future__ import annotations

from typing import Callable

import torch

from .networks import WorldModel

Policy = Callable[[torch.Tensor], torch.Tensor]


@torch.no_grad()
def imagined_return(model: WorldModel, obs: torch.Tensor, gamma: float, horizon: int, *,
                    actions: torch.Tensor | None = None, policy: Policy | None = None,
                    value: Policy | None = None, alive: torch.Tensor | None = None
                    ) -> torch.Tensor:
    """Discounted model return [N] from start states [N, S].

    Exactly one of ``actions`` ([N, H, A], open loop) or ``policy`` (closed loop) gives the
    actions; ``value`` (e.g. ``StateValue(actor_t, critic_t)``) adds the terminal bootstrap,
    None leaves it out; ``alive`` [N] masks start states that are already terminal.
    """
    if (actions is None) == (policy is None):
        raise ValueError("imagined_return needs exactly one of actions or policy")
    n = obs.shape[0]
    ret = torch.zeros(n, dtype=obs.dtype, device=obs.device)
    if alive is None:
        alive = torch.ones(n, dtype=obs.dtype, device=obs.device)
    s = obs
    for t in range(horizon):
        a = actions[:, t] if actions is not None else policy(s)
        s, r, p_term = model.step(s, a)
        ret = ret + (gamma ** t) * alive * r
        if p_term is not None:
            alive = alive * (p_term < 0.5).float()
    if value is not None:
        ret = ret + (gamma ** horizon) * alive * value(s)
    return ret


@torch.no_grad()
def policy_actions(model: WorldModel, obs: torch.Tensor, policy: Policy,
                   horizon: int) -> torch.Tensor:
    """The open-loop actions [N, H, A] that ``policy`` takes along its own model rollout."""
    s, acts = obs, []
    for _ in range(horizon):
        a = policy(s)
        acts.append(a)
        s = model.next_obs(s, a)
    return torch.stack(acts, 1)
