"""Imagined rollouts under the learned world model: the one return estimate that the planner's
score and the MVE critic target share.

    G(s_0) = sum_{t<H} gamma^t alive_t r_hat(s_t, a_t) + gamma^H alive_H V(s_H)

``alive_t`` drops to 0 after a predicted termination (a model with a termination head), so a
rollout that "fell" collects neither reward nor bootstrap afterwards. The actions come either
from a fixed open-loop sequence (the planner's samples) or from a policy evaluated on the
imagined states (MVE's mu'). Everything created here lives on the device of the start states.

The start states are rolled out ``ROWS`` at a time, terminal value included: the planner's
B x K rows (8,192 for the shipped pendulum config) would otherwise push [rows, 256] hidden
activations through memory at every layer and step, and a chunk's stay in cache. Rows are
independent, so chunking changes no result.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import torch

from .networks import StateValue, WorldModel

Policy = Callable[[torch.Tensor], torch.Tensor]
ROWS = 1024


class Rollout(NamedTuple):
    """The parts of G for N start states, each [N] (``last_obs`` [N, S])."""

    reward: torch.Tensor            # sum_{t<H} gamma^t alive_t r_hat_t
    last_obs: torch.Tensor          # s_H
    alive: torch.Tensor             # alive_H
    value: torch.Tensor | None      # V(s_H), when a value was given

    def total(self, gamma: float, horizon: int) -> torch.Tensor:
        """G; the reward sum alone without a value."""
        if self.value is None:
            return self.reward
        return self.reward + (gamma ** horizon) * self.alive * self.value


@torch.no_grad()
def imagine(model: WorldModel, obs: torch.Tensor, gamma: float, horizon: int, *,
            actions: torch.Tensor | None = None, policy: Policy | None = None,
            value: Policy | None = None, alive: torch.Tensor | None = None,
            rows: int = ROWS) -> Rollout:
    """Roll the model forward from start states [N, S] for ``horizon`` steps.

    Exactly one of ``actions`` ([N, H, A], open loop) or ``policy`` (closed loop) gives the
    actions; ``value`` (e.g. ``StateValue(actor_t, critic_t)``) is evaluated at s_H;
    ``alive`` [N] masks start states that are already terminal.
    """
    if (actions is None) == (policy is None):
        raise ValueError("imagine needs exactly one of actions or policy")
    n, kw = obs.shape[0], {"dtype": obs.dtype, "device": obs.device}
    reward, alive_out, last = torch.empty(n, **kw), torch.empty(n, **kw), torch.empty_like(obs)
    values = torch.empty(n, **kw) if value is not None else None
    step = model.rollout_step()
    for lo in range(0, n, rows):
        rs = slice(lo, min(lo + rows, n))
        s = obs[rs]
        ret = torch.zeros(s.shape[0], **kw)
        al = torch.ones(s.shape[0], **kw) if alive is None else alive[rs]
        for t in range(horizon):
            a = actions[rs, t] if actions is not None else policy(s)
            s, r, p_term = step(s, a)
            ret = ret + (gamma ** t) * al * r
            if p_term is not None:
                al = al * (p_term < 0.5).float()
        reward[rs], alive_out[rs], last[rs] = ret, al, s
        if values is not None:
            values[rs] = value(s)
    return Rollout(reward, last, alive_out, values)


@torch.no_grad()
def imagine_fast(model: WorldModel, obs: torch.Tensor, gamma: float, horizon: int,
                 actions: torch.Tensor, value: StateValue | None = None,
                 rows: int = ROWS, value_dtype: torch.dtype | None = None) -> Rollout:
    """:func:`imagine` for open-loop ``actions`` [N, H, A] through the feature-major folded
    model and value (``WorldModel.feature_major``, ``StateValue.feature_major``): the same
    rollout up to float rounding, for the planner's fast precision; ``value_dtype``: the
    value's hidden layers in that dtype (precision bf16)."""
    n, s_dim = obs.shape
    step = model.feature_major()
    value_t = value.feature_major(value_dtype) if value is not None else None
    acts = actions.permute(1, 2, 0).contiguous()             # [H, A, N]
    obs_t = obs.t()
    kw = {"dtype": obs.dtype, "device": obs.device}
    reward, alive_out, last = torch.empty(n, **kw), torch.empty(n, **kw), torch.empty_like(obs)
    values = torch.empty(n, **kw) if value is not None else None
    hidden = step.hidden_buffer(min(rows, n), obs)
    x = torch.empty(s_dim + actions.shape[-1], min(rows, n), **kw)
    for lo in range(0, n, rows):
        rs, c = slice(lo, min(lo + rows, n)), min(rows, n - lo)
        xc, hc = x[:, :c], hidden[:, :c]
        xc[:s_dim] = obs_t[:, rs]
        ret = torch.zeros(c, **kw)
        al = torch.ones(c, **kw)
        for t in range(horizon):
            xc[s_dim:] = acts[t, :, rs]
            delta, r, *term = step(xc, hc)
            xc[:s_dim] += delta
            if term:
                ret.addcmul_(al, r[0], value=gamma ** t)
                al.mul_(term[0][0] < 0)
            else:
                ret.add_(r[0], alpha=gamma ** t)
        reward[rs], alive_out[rs], last[rs] = ret, al, xc[:s_dim].t()
        if values is not None:
            values[rs] = value_t(xc[:s_dim])
    return Rollout(reward, last, alive_out, values)


def imagined_return(model: WorldModel, obs: torch.Tensor, gamma: float, horizon: int,
                    **kw) -> torch.Tensor:
    """G [N] from start states [N, S]; the arguments as for :func:`imagine`."""
    return imagine(model, obs, gamma, horizon, **kw).total(gamma, horizon)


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
