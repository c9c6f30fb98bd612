"""MPC with the target value as terminal reward (the paper's problem (2)): random shooting,
CEM and MPPI.

The planner scores K sampled action sequences of horizon H for a whole batch of start states
in one chain of tensor ops (the only Python loops run over the H time steps and the rounds):

    score = sum_{t<H} gamma^t r_hat(s_t, a_t) + gamma^H Q'(s_H, mu'(s_H))

and returns the first action of the best sequence for each start state. The rollout and the
terminal value come from ``rollout.imagine`` (shared with the MVE target); this module only
samples sequences and picks the best. Every tensor it creates lives on the device of the
start states.

``random`` (the paper) draws all K sequences at once. ``cem`` and ``mppi`` (after TD-MPC2's
planner) spend the same K scored sequences in ``iterations`` rounds: the first round draws as
random shooting does (or, warm-started, half around the previous env step's shifted plan and
half as random shooting draws, so mu's proposals stay in the round, as in TD-MPC2), each
later round draws from a per-state diagonal Gaussian over the H x A sequence refitted to the
previous round's elites (cem: their mean and std; mppi: weighted by exp(score / temperature)),
its mean always scored as sample 0. The label is the best sequence scored in any round, so
one round is random shooting itself and more rounds can only move samples, never add model
evaluations.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import torch

from .config import PLAN_PRECISION, PLAN_SAMPLING, PLANNERS, Config
from .networks import Actor, Critic, SoftStateValue, StateValue, WorldModel
from .rollout import Rollout, imagine, imagine_fast, policy_actions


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
    them on trained pendulum agents); ``rescore`` > 0 with bf16: each state's best ``rescore``
    sequences by the bf16 score are scored again with the float32 value (``rescore_best``),
    so bf16 only shortlists and float32 picks. ``keep_samples`` returns every sequence and
    score (tests, diagnostics). ``method`` and the fields after it: see the module docstring
    and ``PlannerConfig`` (``elite_frac``, ``std`` and ``min_std`` as there).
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
    method: str = "random"
    iterations: int = 4
    elite_frac: float = 0.125
    temperature: float = 0.5
    std: float = 0.5
    min_std: float = 0.05
    rescore: int = 0

    def __post_init__(self) -> None:
        # the box may come as tensors or arrays; stored as floats so settings stay plain data
        object.__setattr__(self, "action_low", tuple(float(v) for v in self.action_low))
        object.__setattr__(self, "action_high", tuple(float(v) for v in self.action_high))
        if self.sampling not in PLAN_SAMPLING:
            raise ValueError(f"unknown planner sampling {self.sampling!r}")
        if self.precision not in PLAN_PRECISION:
            raise ValueError(f"unknown planner precision {self.precision!r}")
        if self.method not in PLANNERS:
            raise ValueError(f"unknown planner {self.method!r}")
        if self.iterations < 1 or not 0.0 < self.elite_frac <= 1.0 or self.temperature <= 0 \
                or self.std <= 0 or self.min_std < 0:
            raise ValueError("planner needs iterations >= 1, 0 < elite_frac <= 1, "
                             "temperature > 0, std > 0 and min_std >= 0")
        if self.rescore < 0:
            raise ValueError(f"planner needs rescore >= 0, got {self.rescore}")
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
                   sampling=p.plan_sampling, noise=p.plan_noise, precision=p.plan_precision,
                   method=p.planner, iterations=p.plan_iterations,
                   elite_frac=p.plan_elite_frac, temperature=p.plan_temperature,
                   std=p.plan_std, min_std=p.plan_min_std, rescore=p.plan_rescore)

    @property
    def rounds(self) -> tuple[int, ...]:
        """Sequences scored in each round: K in total (cem/mppi: the first round also takes
        the remainder of K // iterations; never more rounds than K)."""
        if self.method == "random":
            return (self.num_samples,)
        n = min(self.iterations, self.num_samples)
        per = self.num_samples // n
        return (self.num_samples - per * (n - 1),) + (per,) * (n - 1)


@dataclass
class PlanResult:
    """Planner output for B start states: the best first ``action`` [B, A] and its
    ``best_score`` [B]; with ``keep_samples``, ``scores`` [B, K] and ``sequences`` [B, K, H, A]
    (cem/mppi: every round's, in order); cem/mppi: ``mean`` [B, H, A], the Gaussian's mean
    after the last round (what the next env step warm-starts from, see ``shift_plan``)."""

    action: torch.Tensor
    best_score: torch.Tensor
    scores: torch.Tensor | None = None
    sequences: torch.Tensor | None = None
    mean: torch.Tensor | None = None


def sample_sequences(batch: int, k: int, horizon: int, low: torch.Tensor, high: torch.Tensor,
                     generator: torch.Generator | None = None) -> torch.Tensor:
    """Uniform action sequences in the action box, shape [B, K, H, A], on ``low``'s device."""
    u = torch.rand(batch, k, horizon, low.shape[0], generator=generator, device=low.device)
    return low + u * (high - low)


@torch.no_grad()
def score_sequences(states: torch.Tensor, sequences: torch.Tensor, model: WorldModel,
                    gamma: float, value: StateValue | SoftStateValue | None,
                    fast: bool = False,
                    value_dtype: torch.dtype | None = None, rescore: int = 0) -> torch.Tensor:
    """Scores [B, K] of action sequences [B, K, H, A] rolled out from states [B, S];
    ``value`` None scores without the terminal bootstrap; ``fast``: precision="fast";
    ``value_dtype`` (with ``fast``): the terminal value's hidden layers in that dtype;
    ``rescore`` (with ``value_dtype``): each state's best ``rescore`` scores are replaced by
    their float32 ones (``rescore_best``)."""
    b, k, horizon, a_dim = sequences.shape
    s = states.unsqueeze(1).expand(b, k, states.shape[-1]).reshape(b * k, -1)
    acts = sequences.reshape(b * k, horizon, a_dim)
    if fast:
        roll = imagine_fast(model, s, gamma, horizon, acts, value, value_dtype=value_dtype)
    else:
        roll = imagine(model, s, gamma, horizon, actions=acts, value=value)
    scores = roll.total(gamma, horizon).view(b, k)
    if rescore and value is not None and value_dtype is not None:
        rescore_best(scores, roll, value, gamma, horizon, rescore)
    return scores


def rescore_best(scores: torch.Tensor, roll: Rollout, value: StateValue | SoftStateValue,
                 gamma: float, horizon: int, m: int) -> None:
    """Replace, in place, each row's ``m`` best low-precision scores [B, K] by the same
    rollouts' scores with the float32 feature-major terminal value (precision fast's).

    The rollout's reward and s_H are float32 already; only V(s_H) is recomputed, on B x m of
    the B x K rows. Low precision then only chooses which sequences reach the float32
    comparison, and with m above its rounding band the label is the one fast would pick."""
    b, k = scores.shape
    top = scores.topk(min(m, k), dim=1).indices
    rows = (top + k * torch.arange(b, device=scores.device).unsqueeze(1)).reshape(-1)
    v = value.feature_major()(roll.last_obs[rows].t().contiguous())
    exact = roll.reward[rows] + (gamma ** horizon) * roll.alive[rows] * v
    scores.view(-1)[rows] = exact


def _value_dtype(st: "PlannerSettings") -> torch.dtype | None:
    """The terminal value's hidden-layer dtype under ``st.precision`` (None: float32)."""
    return torch.bfloat16 if st.precision == "bf16" else None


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


def shift_plan(mean: torch.Tensor, horizon: int) -> torch.Tensor | None:
    """The previous env step's plan [B, H', A] advanced by one step for a plan of ``horizon``:
    its first action (executed) dropped, the last one repeated to fill (or the tail cut when
    H shrank). None when nothing is left (H' = 1, or H = 0)."""
    rest = mean[:, 1:]
    if rest.shape[1] == 0 or horizon == 0:
        return None
    if rest.shape[1] >= horizon:
        return rest[:, :horizon]
    return torch.cat([rest, rest[:, -1:].expand(-1, horizon - rest.shape[1], -1)], 1)


def gaussian_sequences(mean: torch.Tensor, std: torch.Tensor, k: int, low: torch.Tensor,
                       high: torch.Tensor, generator: torch.Generator | None = None
                       ) -> torch.Tensor:
    """K draws [B, K, H, A] from per-state diagonal Gaussians (``mean``, ``std`` [B, H, A]),
    clipped to the action box; sample 0 is the mean itself."""
    eps = torch.randn(mean.shape[0], k, *mean.shape[1:], generator=generator,
                      device=mean.device) * std.unsqueeze(1)
    eps[:, 0] = 0.0
    return torch.maximum(torch.minimum(mean.unsqueeze(1) + eps, high), low)


def refit(sequences: torch.Tensor, scores: torch.Tensor, settings: PlannerSettings,
          min_std: torch.Tensor, max_std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The next round's Gaussian (mean, std [B, H, A]) from one round's sequences
    [B, k, H, A] and scores [B, k]: the best ``elite_frac`` of them (at least one), equally
    weighted (cem) or by exp((score - best) / (temperature x std of the elite scores)) (mppi);
    the std clamped to [min_std, max_std] (max_std wins if smaller)."""
    b, k, horizon, a_dim = sequences.shape
    e = min(k, max(1, round(settings.elite_frac * k)))
    top, idx = scores.topk(e, dim=1)
    elites = sequences.gather(1, idx[:, :, None, None].expand(b, e, horizon, a_dim))
    if settings.method == "mppi":
        spread = top.std(1, unbiased=False, keepdim=True) * settings.temperature
        w = torch.softmax((top - top[:, :1]) / spread.clamp_min(1e-12), 1)
    else:
        w = torch.full_like(top, 1.0 / e)
    w = w[:, :, None, None]
    mean = (w * elites).sum(1)
    std = (w * (elites - mean.unsqueeze(1)) ** 2).sum(1).sqrt()
    return mean, torch.minimum(torch.maximum(std, min_std), max_std)


def first_sequences(states: torch.Tensor, settings: PlannerSettings, k: int, model: WorldModel,
                    actor: Actor, actor_t: Actor, low: torch.Tensor, high: torch.Tensor,
                    generator: torch.Generator | None = None) -> torch.Tensor:
    """Random shooting's K sequences [B, K, H, A] under ``settings.sampling``."""
    st, n = settings, states.shape[0]
    if st.sampling in ("policy", "mixed"):
        local = k if st.sampling == "policy" else max(1, k // 2)
        seqs = perturb_sequence(policy_sequence(states, st.horizon, model, actor), local,
                                st.noise, low, high, generator)
        if local < k:
            seqs = torch.cat([seqs, sample_sequences(n, k - local, st.horizon,
                                                     low, high, generator)], 1)
    else:
        seqs = sample_sequences(n, k, st.horizon, low, high, generator)
        if st.include_policy:
            seqs[:, :1] = policy_sequence(states, st.horizon, model, actor_t)
    return seqs


@torch.no_grad()
def plan(states: torch.Tensor, settings: PlannerSettings, model: WorldModel, actor: Actor,
         actor_t: Actor, critic_t: Critic, generator: torch.Generator | None = None,
         warm: torch.Tensor | None = None,
         value: StateValue | SoftStateValue | None = None) -> PlanResult:
    """Best first action per start state. H = 0 returns mu(s) exactly (plain DDPG).

    Policy-centred sampling perturbs the online actor mu, so each label is a local improvement
    of mu itself (centring on the lagging mu' would pull mu back towards mu'); the terminal
    value is the target pair's Q'(s, mu'(s)), or ``value`` where given (learner=sac: the soft
    V of ``SoftStateValue``). ``generator`` must live on the states' device.
    ``warm`` [B, H, A] (cem/mppi; ``shift_plan`` of the previous step's ``mean``): the first
    half of the first round (rounded up) is drawn around it with std ``settings.std`` (sample
    0 the plan itself), the rest as a cold first round draws them (``first_sequences``).
    """
    st, n = settings, states.shape[0]
    if st.horizon == 0:
        return PlanResult(actor(states), torch.full((n,), float("nan"), device=states.device))
    low = torch.tensor(st.action_low, dtype=states.dtype, device=states.device)
    high = torch.tensor(st.action_high, dtype=states.dtype, device=states.device)
    if not st.terminal_value:
        value = None
    elif value is None:
        value = StateValue(actor_t, critic_t)
    if st.method != "random":
        return _iterate(states, st, model, actor, actor_t, value, low, high, generator, warm)
    seqs = first_sequences(states, st, st.num_samples, model, actor, actor_t, low, high,
                           generator)
    scores = score_sequences(states, seqs, model, st.gamma, value, st.precision != "exact",
                             _value_dtype(st), st.rescore)
    best_score, best = scores.max(1)
    action = seqs[torch.arange(n, device=states.device), best, 0]
    return PlanResult(action, best_score, scores if st.keep_samples else None,
                      seqs if st.keep_samples else None)


def _iterate(states: torch.Tensor, st: PlannerSettings, model: WorldModel, actor: Actor,
             actor_t: Actor, value: StateValue | SoftStateValue | None, low: torch.Tensor,
             high: torch.Tensor,
             generator: torch.Generator | None, warm: torch.Tensor | None) -> PlanResult:
    """cem / mppi: ``st.rounds`` rounds, each refitting the Gaussian to its elites."""
    n, a_dim = states.shape[0], low.shape[0]
    half = ((high - low) / 2).expand(n, st.horizon, a_dim)
    max_std, min_std = half * st.std, half * st.min_std
    all_seqs, all_scores = [], []
    mean = std = None
    for i, k in enumerate(st.rounds):
        if i > 0:
            seqs = gaussian_sequences(mean, std, k, low, high, generator)
        elif warm is not None:
            if warm.shape != (n, st.horizon, a_dim):
                raise ValueError(f"warm start plan of shape {tuple(warm.shape)}, expected "
                                 f"{(n, st.horizon, a_dim)}")
            # a round drawn only around the shifted plan loses mu's rollout and its
            # perturbations, and on HalfCheetah the plan then drifts to a worse gait than a
            # cold start finds (docs/results.md, "Planners"); TD-MPC2 keeps its policy's
            # samples next to the warm Gaussian for the same reason
            near = k - k // 2
            seqs = gaussian_sequences(warm, max_std, near, low, high, generator)
            if k > near:
                seqs = torch.cat([seqs, first_sequences(states, st, k - near, model, actor,
                                                        actor_t, low, high, generator)], 1)
        else:
            seqs = first_sequences(states, st, k, model, actor, actor_t, low, high, generator)
        scores = score_sequences(states, seqs, model, st.gamma, value, st.precision != "exact",
                                 _value_dtype(st), st.rescore)
        all_seqs.append(seqs)
        all_scores.append(scores)
        mean, std = refit(seqs, scores, st, min_std, max_std)
    seqs, scores = torch.cat(all_seqs, 1), torch.cat(all_scores, 1)
    best_score, best = scores.max(1)
    action = seqs[torch.arange(n, device=states.device), best, 0]
    return PlanResult(action, best_score, scores if st.keep_samples else None,
                      seqs if st.keep_samples else None, mean)
