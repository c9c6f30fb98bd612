"""The four function approximators of GT-Mb-Mf: actor mu, critic Q, dynamics f, reward r."""
from __future__ import annotations

import itertools
import math

from typing import NamedTuple

import torch
from torch import nn


def mlp(inp: int, out: int, hidden: list[int], act: type[nn.Module] = nn.ReLU,
        layer_norm: bool = False) -> nn.Sequential:
    """Linear, [LayerNorm,] act, ..., Linear: ``layer_norm`` normalises each hidden layer's
    pre-activations over its units (TD-MPC2's and RLPD's critics)."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(inp, width), *([nn.LayerNorm(width)] if layer_norm else []), act()]
        inp = width
    layers.append(nn.Linear(inp, out))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Deterministic policy mu(s), squashed by tanh into the action box."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int],
                 act_low: torch.Tensor | list, act_high: torch.Tensor | list) -> None:
        super().__init__()
        self.net = mlp(obs_dim, act_dim, hidden)
        low = torch.as_tensor(act_low, dtype=torch.float32)
        high = torch.as_tensor(act_high, dtype=torch.float32)
        self.register_buffer("scale", (high - low) / 2)
        self.register_buffer("bias", (high + low) / 2)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs)) * self.scale + self.bias


# SB3's bounds on the Gaussian actor's log std (and CleanRL's): wide enough never to bind in
# practice, tight enough that exp() and 1 / std stay finite.
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


def tanh_log_det(u: torch.Tensor) -> torch.Tensor:
    """log(1 - tanh(u)^2) per element, without the cancellation of the naive form at large
    |u|: 2 (log 2 - u - softplus(-2u))."""
    return 2.0 * (math.log(2.0) - u - nn.functional.softplus(-2.0 * u))


class GaussianActor(nn.Module):
    """SAC's squashed Gaussian policy pi(a|s): a = tanh(u) * scale + bias, u ~ N(m(s), s(s)).

    One MLP with 2 A outputs, the means then the log stds (SB3's mu and log_std heads on a
    shared trunk are the same function class). ``forward`` is the deterministic action
    tanh(m(s)) in the box, so everything that acts with "the actor" (evaluation, the planner's
    H = 0 and policy rollouts) gets the mean. Log-probabilities are of the squashed action in
    [-1, 1]^A, before the affine map to the box (SB3's convention): the target entropy -A then
    means the same for every action box.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int],
                 act_low: torch.Tensor | list, act_high: torch.Tensor | list) -> None:
        super().__init__()
        self.act_dim = act_dim
        self.net = mlp(obs_dim, 2 * act_dim, hidden)
        low = torch.as_tensor(act_low, dtype=torch.float32)
        high = torch.as_tensor(act_high, dtype=torch.float32)
        self.register_buffer("scale", (high - low) / 2)
        self.register_buffer("bias", (high + low) / 2)

    def mean_log_std(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.net(obs)
        mean, log_std = out[..., :self.act_dim], out[..., self.act_dim:]
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.mean_log_std(obs)[0]) * self.scale + self.bias

    def sample(self, obs: torch.Tensor, eps: torch.Tensor | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """(action in the box, log pi(a|s) [N]) by reparameterisation, so both carry gradients
        to the actor. ``eps`` (standard normal, like the means) fixes the draw (tests, the
        policy node's own generator); None draws from torch's generator."""
        mean, log_std = self.mean_log_std(obs)
        if eps is None:
            eps = torch.randn_like(mean)
        u = mean + log_std.exp() * eps
        log_prob = (-0.5 * eps.pow(2) - log_std - HALF_LOG_2PI - tanh_log_det(u)).sum(-1)
        return torch.tanh(u) * self.scale + self.bias, log_prob

    def mode_log_prob(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(the mean action, log pi of it [N]): ``sample`` at eps = 0."""
        return self.sample(obs, torch.zeros(obs.shape[:-1] + (self.act_dim,),
                                            dtype=obs.dtype, device=obs.device))


class Critic(nn.Module):
    """Q(s, a), optionally with a second head for clipped double Q (TD3).

    ``forward`` is the first head (what the actor ascends); ``value`` is the smaller of the
    heads (what TD targets and the planner's terminal value bootstrap from, so an
    over-estimating head cannot inflate them); ``heads`` gives every head for the loss.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], twin: bool = False,
                 layer_norm: bool = False) -> None:
        super().__init__()
        self.net = mlp(obs_dim + act_dim, 1, hidden, layer_norm=layer_norm)
        self.net2 = mlp(obs_dim + act_dim, 1, hidden, layer_norm=layer_norm) if twin else None

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, act], -1)).squeeze(-1)

    def heads(self, obs: torch.Tensor, act: torch.Tensor) -> list[torch.Tensor]:
        x = torch.cat([obs, act], -1)
        nets = [self.net] if self.net2 is None else [self.net, self.net2]
        return [net(x).squeeze(-1) for net in nets]

    def value(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        if self.net2 is None:
            return self(obs, act)
        q1, q2 = self.heads(obs, act)
        return torch.minimum(q1, q2)


class StateValue:
    """V(s) = Q(s, mu(s)) from an actor and a critic (the smaller head of a twin critic): the
    bootstrap at the end of an imagined rollout, for the planner's score and the MVE target."""

    def __init__(self, actor: Actor, critic: Critic) -> None:
        self.actor, self.critic = actor, critic

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic.value(obs, self.actor(obs))

    @torch.no_grad()
    def feature_major(self, hidden_dtype: torch.dtype | None = None) -> "FeatureMajorValue":
        """The same V on feature-major states [S, N], up to float rounding (``hidden_dtype``:
        see FeatureMajorMLP)."""
        return FeatureMajorValue(self, hidden_dtype)


class SoftStateValue:
    """SAC's soft V(s) = min_i Q_i(s, a) - alpha log pi(a|s) at the policy's mean action a
    (``GaussianActor.mode_log_prob``), the planner's terminal value for learner=sac.

    The mean, not a draw a ~ pi: the planner ranks the K sequences of one start state by their
    scores, and a draw per sequence would add noise to each score that the argmax then
    selects for (the luckiest draw wins). At the mean the estimate is deterministic; it differs
    from E_a~pi[Q - alpha log pi] by the curvature of Q over pi's spread and by alpha times a
    constant (E[-log N] = -log N(mean) + A / 2), which the same gamma^H shifts for every
    sequence of a start state and so never changes a label. ``alpha`` is a float, read when
    the value is built (once per planner call).
    """

    def __init__(self, actor: GaussianActor, critic: "Critic", alpha: float) -> None:
        self.actor, self.critic, self.alpha = actor, critic, float(alpha)

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        a, log_prob = self.actor.mode_log_prob(obs)
        return self.critic.value(obs, a) - self.alpha * log_prob

    @torch.no_grad()
    def feature_major(self, hidden_dtype: torch.dtype | None = None) -> "FeatureMajorSoftValue":
        return FeatureMajorSoftValue(self, hidden_dtype)


class Normalizer(nn.Module):
    """Fixed affine (x - mean) / std, refreshed from replay-buffer statistics.

    Buffers, not parameters: they travel in state_dict (checkpoints) but get no gradient.
    """

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def set(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        self.mean.copy_(mean)
        self.std.copy_(std.clamp_min(1e-6))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def inverse(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean


class ModelStep(NamedTuple):
    """One predicted transition, in environment units; ``p_term`` is None without a head."""

    next_obs: torch.Tensor
    reward: torch.Tensor
    p_term: torch.Tensor | None


class WorldModel(nn.Module):
    """Learned dynamics s' = s + f(s, a), reward r(s, a) and optional termination logit.

    Inputs are normalised with buffer statistics; the dynamics net predicts the normalised
    state delta, the reward net the normalised reward (the paper's MSE losses (3)-(4), taken in
    normalised units so every state dimension counts equally).
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int],
                 termination_head: bool = False) -> None:
        super().__init__()
        self.in_norm = Normalizer(obs_dim + act_dim)
        self.delta_norm = Normalizer(obs_dim)
        self.reward_norm = Normalizer(1)
        self.dynamics = mlp(obs_dim + act_dim, obs_dim, hidden)
        self.reward = mlp(obs_dim + act_dim, 1, hidden)
        self.termination = mlp(obs_dim + act_dim, 1, hidden) if termination_head else None

    def features(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.in_norm(torch.cat([obs, act], -1))

    def step(self, obs: torch.Tensor, act: torch.Tensor) -> ModelStep:
        """Next state, reward and P(terminated) from one shared input normalisation."""
        x = self.features(obs, act)
        return ModelStep(self._next_obs(obs, x), self._reward(x), self._p_term(x))

    def next_obs(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """The next state alone (a policy rollout that needs no reward)."""
        return self._next_obs(obs, self.features(obs, act))

    def _next_obs(self, obs: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        return obs + self.delta_norm.inverse(self.dynamics(x))

    def _reward(self, x: torch.Tensor) -> torch.Tensor:
        return self.reward_norm.inverse(self.reward(x)).squeeze(-1)

    def _p_term(self, x: torch.Tensor) -> torch.Tensor | None:
        if self.termination is None:
            return None
        return torch.sigmoid(self.termination(x)).squeeze(-1)

    def heads(self) -> list[nn.Sequential]:
        """The nets that read the shared features: dynamics, reward (, termination)."""
        return [n for n in (self.dynamics, self.reward, self.termination) if n is not None]

    @torch.no_grad()
    def rollout_step(self) -> "FusedStep":
        """``step`` for a rollout under frozen weights, at a fraction of its cost."""
        return FusedStep(self)

    @torch.no_grad()
    def feature_major(self) -> "FeatureMajorStep":
        """A faster step for long rollouts, equal to ``step`` up to float rounding."""
        return FeatureMajorStep(self)


class FusedStep:
    """``WorldModel.step`` with the first layers of its heads run as one wider layer.

    A rollout's cost is in the first layers (K = S + A inputs, a few hundred outputs for
    thousands of rows) and in allocating their [N, hidden] outputs; here one matmul writes all
    heads' hidden units into a buffer reused at every step, activated in place. The weights are
    concatenated once per rollout (checkpoints keep the three separate nets), and every output
    equals ``step``'s to the bit (each hidden unit is the same dot product; tests check it).
    Only for inference: the buffer is overwritten at the next call.
    """

    def __init__(self, model: WorldModel) -> None:
        self.model = model
        self.nets = model.heads()
        firsts = [n[0] for n in self.nets]
        self.weight_t = torch.cat([f.weight for f in firsts]).t()
        self.bias = torch.cat([f.bias for f in firsts])
        bounds = list(itertools.accumulate([f.out_features for f in firsts], initial=0))
        self.slices = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
        self.hidden: torch.Tensor | None = None

    def __call__(self, obs: torch.Tensor, act: torch.Tensor) -> ModelStep:
        m = self.model
        x = m.features(obs, act)
        if self.hidden is None or self.hidden.shape[0] != x.shape[0] \
                or self.hidden.device != x.device or self.hidden.dtype != x.dtype:
            self.hidden = torch.empty(x.shape[0], self.bias.shape[0], dtype=x.dtype,
                                      device=x.device)
        h = torch.addmm(self.bias, x, self.weight_t, out=self.hidden).relu_()
        outs = []
        for net, sl in zip(self.nets, self.slices):
            y = h[:, sl]
            for layer in net[2:]:
                y = layer(y)
            outs.append(y)
        next_obs = obs + m.delta_norm.inverse(outs[0])
        reward = m.reward_norm.inverse(outs[1]).squeeze(-1)
        p_term = torch.sigmoid(outs[2]).squeeze(-1) if len(outs) > 2 else None
        return ModelStep(next_obs, reward, p_term)


class FeatureMajorStep:
    """``WorldModel.step`` on feature-major inputs ([S + A, N]) with the normalisers folded into
    the weights: the same function, rounded differently.

    Feature-major, a layer is W [out, in] @ X [in, N]: N, the long dimension, is contiguous,
    which is where the matmul kernels are fast for the model's thin layers (4 inputs, 3 or 1
    outputs), and a head's hidden units are a contiguous block of rows of the fused first
    layer. Folding (x - m) / s into the first layer and y * s + m into the last ones removes
    four elementwise passes per step. The termination head returns its logit: P >= 0.5 is
    logit >= 0.
    """

    def __init__(self, model: WorldModel) -> None:
        nets = model.heads()
        firsts = [n[0] for n in nets]
        w = torch.cat([f.weight for f in firsts]) / model.in_norm.std
        self.w1, self.b1 = w, (torch.cat([f.bias for f in firsts]) - w @ model.in_norm.mean
                               ).unsqueeze(1)
        self.width = self.b1.shape[0]
        outs = [model.delta_norm, model.reward_norm, None]
        self.heads: list[tuple[slice, list[tuple[torch.Tensor, torch.Tensor]]]] = []
        lo = 0
        for net, first, norm in zip(nets, firsts, outs):
            layers = [(m.weight, m.bias.unsqueeze(1)) for m in list(net)[2:]
                      if isinstance(m, nn.Linear)]
            if norm is not None:
                w_last, b_last = layers[-1]
                scale, shift = norm.std.unsqueeze(1), norm.mean.unsqueeze(1)
                layers[-1] = (w_last * scale, b_last * scale + shift)
            self.heads.append((slice(lo, lo + first.out_features), layers))
            lo += first.out_features

    def hidden_buffer(self, rows: int, like: torch.Tensor) -> torch.Tensor:
        return torch.empty(self.width, rows, dtype=like.dtype, device=like.device)

    def __call__(self, x: torch.Tensor, hidden: torch.Tensor) -> list[torch.Tensor]:
        """[delta [S, N], reward [1, N] (, termination logit [1, N])] for x = [s; a] [S + A, N];
        ``hidden`` is a [width, N] scratch buffer."""
        h = torch.addmm(self.b1, self.w1, x, out=hidden).relu_()
        outs = []
        for rows, layers in self.heads:
            y = h[rows]
            for i, (w, b) in enumerate(layers):
                y = torch.addmm(b, w, y)
                if i < len(layers) - 1:
                    y = y.relu_()
            outs.append(y)
        return outs


class FeatureMajorMLP:
    """An ``mlp`` (Linear, [LayerNorm,] ReLU, ..., Linear) on feature-major inputs [in, N] ->
    [out, N].

    W [out, in] @ X [in, N] keeps N contiguous, which the thin first and last layers of the
    actor and critic run fastest with; hidden layers write into buffers reused across calls
    of the same width and activate in place. A LayerNorm normalises over the units, dim 0
    here. Inference only.

    ``hidden_dtype`` (e.g. torch.bfloat16): the hidden-to-hidden layers, almost all of the
    FLOPs of a wide MLP with few inputs and outputs, run in that dtype (bfloat16 matmuls use
    AMX / AVX512-BF16 units or tensor cores, several times float32's rate there); the thin
    first and last layers stay in the input's dtype, so the output keeps its resolution and
    only the hidden activations are rounded (to about 3 significant digits for bfloat16).
    A LayerNorm's mean and variance are taken in float32 whatever the layer's dtype (a sum
    of 256 bfloat16 terms would lose the small differences it normalises by).
    """

    def __init__(self, net: nn.Sequential, hidden_dtype: torch.dtype | None = None) -> None:
        self.layers: list[tuple[torch.Tensor, torch.Tensor]] = []
        self.norms: list[nn.LayerNorm | None] = []
        mods = list(net)
        while mods:
            linear = mods.pop(0)
            if not isinstance(linear, nn.Linear):
                raise TypeError("FeatureMajorMLP expects Linear, [LayerNorm,] ReLU, ..., Linear")
            self.layers.append((linear.weight, linear.bias.unsqueeze(1)))
            if not mods:
                break
            norm = mods.pop(0) if isinstance(mods[0], nn.LayerNorm) else None
            if not mods or not isinstance(mods.pop(0), nn.ReLU):
                raise TypeError("FeatureMajorMLP expects Linear, [LayerNorm,] ReLU, ..., Linear")
            self.norms.append(None if norm is None else
                              (norm.weight.unsqueeze(1), norm.bias.unsqueeze(1), norm.eps))
        if hidden_dtype is not None:
            self.layers[1:-1] = [(w.to(hidden_dtype), b.to(hidden_dtype))
                                 for w, b in self.layers[1:-1]]
        self.buffers: dict[int, torch.Tensor] = {}

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        out_dtype = x.dtype
        for i, (w, b) in enumerate(self.layers[:-1]):
            x = x.to(w.dtype)
            buf = self.buffers.get(i)
            if buf is None or buf.shape[1] != x.shape[1] or buf.device != x.device \
                    or buf.dtype != x.dtype:
                buf = self.buffers[i] = torch.empty(w.shape[0], x.shape[1], dtype=x.dtype,
                                                    device=x.device)
            x = torch.addmm(b, w, x, out=buf)
            if self.norms[i] is not None:
                x = _layer_norm_dim0(x, *self.norms[i])
            x = x.relu_()
        w, b = self.layers[-1]
        return torch.addmm(b, w, x.to(out_dtype))


def _layer_norm_dim0(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor,
                     eps: float) -> torch.Tensor:
    """LayerNorm over dim 0 of a feature-major [units, N] block, written back into x."""
    h = x.float()
    var, mean = torch.var_mean(h, 0, correction=0, keepdim=True)
    h = (h - mean).mul_(torch.rsqrt(var + eps)).mul_(weight).add_(bias)
    return x.copy_(h)


class FeatureMajorValue:
    """:class:`StateValue` on feature-major states [S, N] -> [N] (see FeatureMajorMLP)."""

    def __init__(self, value: StateValue, hidden_dtype: torch.dtype | None = None) -> None:
        actor, critic = value.actor, value.critic
        self.actor = FeatureMajorMLP(actor.net, hidden_dtype)
        self.scale, self.bias = actor.scale.unsqueeze(1), actor.bias.unsqueeze(1)
        self.critics = [FeatureMajorMLP(n, hidden_dtype) for n in (critic.net, critic.net2)
                        if n is not None]

    def __call__(self, obs_t: torch.Tensor) -> torch.Tensor:
        act_t = self.actor(obs_t).tanh_().mul_(self.scale).add_(self.bias)
        x = torch.cat([obs_t, act_t], 0)
        q = self.critics[0](x)[0]
        for critic in self.critics[1:]:
            q = torch.minimum(q, critic(x)[0])
        return q


class FeatureMajorSoftValue:
    """:class:`SoftStateValue` on feature-major states [S, N] -> [N], up to float rounding."""

    def __init__(self, value: SoftStateValue, hidden_dtype: torch.dtype | None = None) -> None:
        actor, critic = value.actor, value.critic
        self.actor, self.act_dim, self.alpha = FeatureMajorMLP(actor.net, hidden_dtype), \
            actor.act_dim, value.alpha
        self.scale, self.bias = actor.scale.unsqueeze(1), actor.bias.unsqueeze(1)
        self.critics = [FeatureMajorMLP(n, hidden_dtype) for n in (critic.net, critic.net2)
                        if n is not None]

    def __call__(self, obs_t: torch.Tensor) -> torch.Tensor:
        out = self.actor(obs_t)
        mean = out[:self.act_dim]
        log_std = out[self.act_dim:].clamp(LOG_STD_MIN, LOG_STD_MAX)
        log_prob = (-log_std - HALF_LOG_2PI - tanh_log_det(mean)).sum(0)
        x = torch.cat([obs_t, torch.tanh(mean) * self.scale + self.bias], 0)
        q = self.critics[0](x)[0]
        for critic in self.critics[1:]:
            q = torch.minimum(q, critic(x)[0])
        return q - self.alpha * log_prob
