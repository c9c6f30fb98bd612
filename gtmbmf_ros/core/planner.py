"""Random-shooting MPC with the target value as terminal reward (the paper's problem (2)).

The planner scores K sampled action sequences of horizon H for a whole batch of start states
in one chain of tensor ops (the only Python loop runs over the H time steps):

    score = sum_{t<H} gamma^t r_hat(s_t, a_t) + gamma^H Q'(s_H, mu'(s_H))

and returns the first action of the best sequence for each start state. The rollout and the
terminal value come from ``rollout.imagine`` (shared with the MVE target); this module only
samples sequences and picks the best. Every tensor it creates lives on the device of the
start states.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import torch

from .config import PLAN_PRECISION, PLAN_SAMPLING, Config
from .networks import Actor, Critic, StateValue, WorldModel
from .rollout import imagine, imagine_fast, policy_actions


@dataclass(frozen=True)
class PlannerSettings:
    """What one planner call needs besides the networks; built per call from the live config.

    ``sampling="uniform"`` is the paper's random shooting (K uniform sequences, the policy's
    own rollout added as sample 0 when ``include_policy``); ``"policy"`` samples K Gaussian
    perturbations (std ``noise`` x the half action range) of the online actor's model
    rollout, sample 0 unperturbed; ``"mixed"``: half of K such perturbations, half uniform.
    ``precision="fast"`` rolls the model out feature-major with its normalisers folded into
    the weights (``WorldModel.feature_major``): the same scores up to float rounding, so a
    label can differ from ``"exact"`` (the reference, reproducible to the bit) only between
    sequences whose scores tie to about 1e-6. ``precision="bf16"``: "fast" with the terminal
    value's hidden-to-hidden layers in bfloat16 (``FeatureMajorMLP``), where most of a plan's
    FLOPs are: Q'(s_H, mu'(s_H)) off by about 1e-3 relative, i.e. by tenths once the critic
    has learned, so labels move between sequences whose scores are that close (30-45 % of
    them on trained pendulum agents). ``keep_samples`` returns every sequence and
    score (tests, diagnostics).
    """

    horizon: int
    num_samples: int
    gamma: float
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    terminal_value: bool = True
    include_policy: bool = False
    sampling: str = "uniform"
    noise: float = 0.3
    precision: str = "exact"
    keep_samples: bool = False

    def __post_init__(self) -> None:
        # the box may come as tensors or arrays; stored as floats so settings stay plain data
        object.__setattr__(self, "action_low", tuple(float(v) for v in self.action_low))
        object.__setattr__(self, "action_high", tuple(float(v) for v in self.action_high))
        if self.sampling not in PLAN_SAMPLING:
            raise ValueError(f"unknown planner sampling {self.sampling!r}")
        if self.precision not in PLAN_PRECISION:
            raise ValueError(f"unknown planner precision {self.precision!r}")
        if self.horizon < 0 or self.num_samples < 1:
            raise ValueError(f"planner needs horizon >= 0 and num_samples >= 1, got "
                             f"{self.horizon} and {self.num_samples}")
        if len(self.action_low) != len(self.action_high):
            raise ValueError("action_low and action_high differ in length")

    @classmethod
    def from_config(cls, cfg: Config, horizon: int, action_low: Sequence[float],
                    action_high: Sequence[float]) -> "PlannerSettings":
        p = cfg.planner
        return cls(horizon=horizon, num_samples=p.num_samples, gamma=cfg.learn.gamma,
                   action_low=action_low, action_high=action_high,
                   terminal_value=p.terminal_value, include_policy=p.include_policy,
                   sampling=p.plan_sampling, noise=p.plan_noise, precision=p.plan_precision)


@dataclass
class PlanResult:
    """Planner output for B start states: the best first ``action`` [B, A] and its
    ``best_score`` [B]; with ``keep_samples``, ``scores`` [B, K] and ``sequences`` [B, K, H, A]."""

    action: torch.Tensor
    best_score: torch.Tensor
    scores: torch.Tensor | None = None
    sequences: torch.Tensor | None = None


def sample_sequences(batch: int, k: int, horizon: int, low: torch.Tensor, high: torch.Tensor,
                     generator: torch.Generator | None = None) -> torch.Tensor:
    """Uniform action sequences in the action box, shape [B, K, H, A], on ``low``'s device."""
    u = torch.rand(batch, k, horizon, low.shape[0], generator=generator, device=low.device)
    return low + u * (high - low)


@torch.no_grad()
def score_sequences(states: torch.Tensor, sequences: torch.Tensor, model: WorldModel,
                    gamma: float, value: StateValue | None, fast: bool = False,
                    value_dtype: torch.dtype | None = None) -> torch.Tensor:
    """Scores [B, K] of action sequences [B, K, H, A] rolled out from states [B, S];
    ``value`` None scores without the terminal bootstrap; ``fast``: precision="fast";
    ``value_dtype`` (with ``fast``): the terminal value's hidden layers in that dtype."""
    b, k, horizon, a_dim = sequences.shape
    s = states.unsqueeze(1).expand(b, k, states.shape[-1]).reshape(b * k, -1)
    acts = sequences.reshape(b * k, horizon, a_dim)
    if fast:
        roll = imagine_fast(model, s, gamma, horizon, acts, value, value_dtype=value_dtype)
    else:
        roll = imagine(model, s, gamma, horizon, actions=acts, value=value)
    return roll.total(gamma, horizon).view(b, k)


@torch.no_grad()
def policy_sequence(states: torch.Tensor, horizon: int, model: WorldModel,
                    actor: Actor) -> torch.Tensor:
    """The actor's own open-loop rollout under the model, shape [B, 1, H, A]."""
    return policy_actions(model, states, actor, horizon).unsqueeze(1)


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
def plan(states: torch.Tensor, settings: PlannerSettings, model: WorldModel, actor: Actor,
         actor_t: Actor, critic_t: Critic,
         generator: torch.Generator | None = None) -> PlanResult:
    """Best first action per start state. H = 0 returns mu(s) exactly (plain DDPG).

    Policy-centred sampling perturbs the online actor mu, so each label is a local improvement
    of mu itself (centring on the lagging mu' would pull mu back towards mu'); the terminal
    value is the target pair's Q'(s, mu'(s)). ``generator`` must live on the states' device.
    """
    st, n = settings, states.shape[0]
    if st.horizon == 0:
        return PlanResult(actor(states), torch.full((n,), float("nan"), device=states.device))
    low = torch.tensor(st.action_low, dtype=states.dtype, device=states.device)
    high = torch.tensor(st.action_high, dtype=states.dtype, device=states.device)
    if st.sampling in ("policy", "mixed"):
        local = st.num_samples if st.sampling == "policy" else max(1, st.num_samples // 2)
        seqs = perturb_sequence(policy_sequence(states, st.horizon, model, actor), local,
                                st.noise, low, high, generator)
        if local < st.num_samples:
            seqs = torch.cat([seqs, sample_sequences(n, st.num_samples - local, st.horizon,
                                                     low, high, generator)], 1)
    else:
        seqs = sample_sequences(n, st.num_samples, st.horizon, low, high, generator)
        if st.include_policy:
            seqs[:, :1] = policy_sequence(states, st.horizon, model, actor_t)
    value = StateValue(actor_t, critic_t) if st.terminal_value else None
    scores = score_sequences(states, seqs, model, st.gamma, value, st.precision != "exact",
                             torch.bfloat16 if st.precision == "bf16" else None)
    best_score, best = scores.max(1)
    action = seqs[torch.arange(n, device=states.device), best, 0]
    return PlanResult(action, best_score, scores if st.keep_samples else None,
                      seqs if st.keep_samples else None)
