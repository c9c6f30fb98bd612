"""Planner correctness: H = 0 is the actor, batching equals brute force, terminal term exact."""
import copy
import dataclasses

import numpy as np
import pytest
import torch

from gtmbmf_ros.core import ddpg as ddpg_module
from gtmbmf_ros.core.ddpg import mve_target

from gtmbmf_ros.core.networks import Actor, Critic, StateValue, WorldModel
from gtmbmf_ros.core.planner import (PlannerSettings, plan, policy_sequence, sample_sequences,
                                     score_sequences)
from gtmbmf_ros.core.replay_buffer import Batch
from gtmbmf_ros.core.rollout import imagine, imagine_fast, imagined_return, policy_actions

OBS, ACT, GAMMA = 3, 2, 0.9
LOW, HIGH = (-2.0, -1.0), (2.0, 1.0)


def settings(horizon, k, **kw):
    return PlannerSettings(horizon=horizon, num_samples=k, gamma=GAMMA, action_low=LOW,
                           action_high=HIGH, **kw)


@pytest.fixture
def nets():
    torch.manual_seed(0)
    low, high = torch.tensor(LOW), torch.tensor(HIGH)
    actor = Actor(OBS, ACT, [16], low, high)
    model = WorldModel(OBS, ACT, [16], termination_head=False)
    critic = Critic(OBS, ACT, [16])
    return actor, Actor(OBS, ACT, [16], low, high), critic, model, low, high


def test_horizon_zero_returns_actor_exactly(nets):
    actor, actor_t, critic, model, low, high = nets
    s = torch.randn(7, OBS)
    p = plan(s, settings(0, 20), model, actor, actor_t, critic)
    assert torch.equal(p.action, actor(s).detach())


def brute_force_score(s0, seq, model, actor_t, critic_t, terminal=True):
    s, total = s0.unsqueeze(0), 0.0
    for t in range(seq.shape[0]):
        s, r, _ = model.step(s, seq[t].unsqueeze(0))
        total += GAMMA ** t * float(r)
    if terminal:
        total += GAMMA ** seq.shape[0] * float(critic_t(s, actor_t(s)))
    return total


def test_batched_best_equals_brute_force(nets):
    actor, actor_t, critic, model, low, high = nets
    s = torch.randn(5, OBS)
    g = torch.Generator().manual_seed(3)
    out = plan(s, settings(4, 12, keep_samples=True), model, actor, actor_t, critic, g)
    for b in range(5):
        with torch.no_grad():
            scores = [brute_force_score(s[b], out.sequences[b, k], model, actor_t, critic)
                      for k in range(12)]
        best = int(np.argmax(scores))
        assert out.best_score[b].item() == pytest.approx(scores[best], rel=1e-5, abs=1e-5)
        assert torch.equal(out.action[b], out.sequences[b, best, 0])
        assert torch.allclose(out.scores[b], torch.tensor(scores), atol=1e-5)


def test_terminal_term_is_exactly_gamma_h_q(nets):
    actor, actor_t, critic, model, low, high = nets
    s = torch.randn(4, OBS)
    seqs = sample_sequences(4, 6, 3, low, high, torch.Generator().manual_seed(1))
    with_v = score_sequences(s, seqs, model, GAMMA, StateValue(actor_t, critic))
    without = score_sequences(s, seqs, model, GAMMA, None)
    with torch.no_grad():
        sh = s.unsqueeze(1).expand(4, 6, OBS).reshape(24, OBS)
        for t in range(3):
            sh, _, _ = model.step(sh, seqs.reshape(24, 3, ACT)[:, t])
        expected = (GAMMA ** 3) * critic(sh, actor_t(sh)).view(4, 6)
    assert torch.allclose(with_v - without, expected, atol=1e-5)
    assert not torch.allclose(expected, torch.zeros_like(expected))


def test_sequences_respect_action_box(nets):
    *_, low, high = nets
    seqs = sample_sequences(8, 50, 5, low, high)
    assert (seqs >= low).all() and (seqs <= high).all()


def test_predicted_termination_stops_reward_and_value():
    torch.manual_seed(0)
    low, high = torch.tensor([-1.0]), torch.tensor([1.0])
    model = WorldModel(2, 1, [8], termination_head=True)
    torch.nn.init.constant_(model.termination[-1].bias, 50.0)   # always "terminated"
    torch.nn.init.zeros_(model.termination[-1].weight)
    actor, critic = Actor(2, 1, [8], low, high), Critic(2, 1, [8])
    s = torch.randn(3, 2)
    seqs = sample_sequences(3, 4, 3, low, high)
    score = score_sequences(s, seqs, model, GAMMA, StateValue(actor, critic))
    _, r0, _ = model.step(s.repeat_interleave(4, 0), seqs.reshape(12, 3, 1)[:, 0])
    assert torch.allclose(score, r0.view(3, 4), atol=1e-6)   # only the first reward counts


# -- plan_sampling = policy / mixed (beyond the paper) ---------------------------------------
def test_policy_sampling_zero_noise_is_the_online_actor(nets):
    actor, actor_t, critic, model, low, high = nets
    s = torch.randn(6, OBS)
    g = torch.Generator().manual_seed(0)
    out = plan(s, settings(3, 10, keep_samples=True, sampling="policy", noise=0.0), model,
               actor, actor_t, critic, g)
    with torch.no_grad():
        assert torch.allclose(out.action, actor(s))          # the online actor, not mu'
        assert not torch.allclose(out.action, actor_t(s))
    base = policy_sequence(s, 3, model, actor)
    assert torch.allclose(out.sequences, base.expand_as(out.sequences))


def test_policy_sampling_perturbs_around_the_actor_and_never_loses_to_it(nets):
    actor, actor_t, critic, model, low, high = nets
    s = torch.randn(8, OBS)
    g = torch.Generator().manual_seed(2)
    out = plan(s, settings(4, 200, keep_samples=True, sampling="policy", noise=0.1), model,
               actor, actor_t, critic, g)
    base = policy_sequence(s, 4, model, actor)
    assert torch.equal(out.sequences[:, 0], base[:, 0])      # sample 0 is unperturbed
    assert (out.sequences >= low).all() and (out.sequences <= high).all()
    dev = (out.sequences - base) / ((high - low) / 2)
    assert 0.05 < dev[:, 1:].std().item() < 0.12             # std ~ noise (a little clipping)
    base_score = score_sequences(s, base, model, GAMMA, StateValue(actor_t, critic))[:, 0]
    assert (out.best_score >= base_score - 1e-6).all()
    assert (out.best_score > base_score + 1e-6).any()        # it improves on mu somewhere


def test_mixed_sampling_is_half_local_half_uniform(nets):
    actor, actor_t, critic, model, low, high = nets
    s = torch.randn(5, OBS)
    g = torch.Generator().manual_seed(4)
    out = plan(s, settings(2, 400, keep_samples=True, sampling="mixed", noise=0.05), model,
               actor, actor_t, critic, g)
    base = policy_sequence(s, 2, model, actor)
    local, glob = out.sequences[:, :200] - base, out.sequences[:, 200:]
    half = (high - low) / 2
    assert (local.abs() / half).max() < 0.4                  # 8 sigma
    u = (glob - low) / (high - low)                         # uniform in the box
    assert abs(u.mean().item() - 0.5) < 0.02 and abs(u.var().item() - 1 / 12) < 0.01
    assert torch.equal(out.sequences[:, 0], base[:, 0])


def test_unknown_sampling_and_bad_sizes_are_rejected():
    for bad in ({"sampling": "cem"}, {"horizon": -1}, {"num_samples": 0},
                {"action_high": (1.0,)}):
        with pytest.raises(ValueError):
            PlannerSettings(**{"horizon": 2, "num_samples": 4, "gamma": GAMMA,
                               "action_low": LOW, "action_high": HIGH, **bad})


# -- the rollout shared with MVE, settings, devices -------------------------------------------
def test_open_and_closed_loop_rollouts_of_a_policy_agree(nets):
    actor, actor_t, critic, model, *_ = nets
    s, value = torch.randn(6, OBS), StateValue(actor_t, critic)
    closed = imagined_return(model, s, GAMMA, 3, policy=actor, value=value)
    opened = imagined_return(model, s, GAMMA, 3, actions=policy_actions(model, s, actor, 3),
                             value=value)
    assert torch.equal(closed, opened)
    with pytest.raises(ValueError):
        imagined_return(model, s, GAMMA, 3)


def test_mve_target_is_the_brute_force_expansion_and_masks_real_terminals(nets):
    actor, actor_t, critic, model, *_ = nets
    torch.manual_seed(1)
    n = 5
    batch = Batch(obs=torch.randn(n, OBS), action=torch.zeros(n, ACT), reward=torch.randn(n),
                  next_obs=torch.randn(n, OBS), terminated=torch.tensor([0., 1., 0., 0., 1.]))
    target = mve_target(batch, actor_t, critic, model, GAMMA, 2)
    with torch.no_grad():
        for i in range(n):
            s, ret = batch.next_obs[i:i + 1], 0.0
            for k in range(2):
                s, r, _ = model.step(s, actor_t(s))
                ret += GAMMA ** k * float(r)
            ret += GAMMA ** 2 * float(critic(s, actor_t(s)))
            expect = float(batch.reward[i]) + GAMMA * ret * (1 - float(batch.terminated[i]))
            assert float(target[i]) == pytest.approx(expect, rel=1e-5, abs=1e-5)


def test_settings_are_frozen_plain_data_built_from_the_config():
    from gtmbmf_ros.core.config import Config
    cfg = Config()
    cfg.planner.num_samples, cfg.planner.plan_sampling = 33, "mixed"
    st = PlannerSettings.from_config(cfg, 4, torch.tensor(LOW), torch.tensor(HIGH))
    assert (st.horizon, st.num_samples, st.sampling, st.gamma) == (4, 33, "mixed", 0.99)
    assert st.action_low == LOW and st.action_high == HIGH
    assert st == PlannerSettings(4, 33, 0.99, LOW, HIGH, sampling="mixed")
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.horizon = 3


@pytest.mark.parametrize("sampling,precision", [("uniform", "exact"), ("policy", "exact"),
                                                ("mixed", "exact"), ("mixed", "fast"),
                                                ("mixed", "bf16")])
def test_planner_creates_every_tensor_on_the_states_device(nets, sampling, precision):
    # the "meta" device stands in for a GPU: a tensor made on the CPU inside the planner
    # would meet meta tensors and raise
    actor, actor_t, critic, model, *_ = nets
    nets_meta = [copy.deepcopy(m).to("meta") for m in (model, actor, actor_t, critic)]
    s = torch.randn(4, OBS, device="meta")
    out = plan(s, settings(3, 8, sampling=sampling, include_policy=True, keep_samples=True,
                           precision=precision), *nets_meta)
    assert out.action.device.type == "meta" and out.action.shape == (4, ACT)
    assert out.scores.shape == (4, 8) and out.best_score.device.type == "meta"
    assert plan(s, settings(0, 8), *nets_meta).best_score.device.type == "meta"


# -- the fast paths: fused first layers, chunked rows, folded feature-major model ------------
def _trained_looking(model, obs_dim):
    """Non-trivial normalisers, so folding them into the weights is actually exercised."""
    g = torch.Generator().manual_seed(7)
    d = model.in_norm.mean.shape[0]
    model.in_norm.set(torch.randn(d, generator=g), torch.rand(d, generator=g) + 0.3)
    model.delta_norm.set(torch.randn(obs_dim, generator=g) * 0.1,
                         torch.rand(obs_dim, generator=g) * 0.2 + 0.05)
    model.reward_norm.set(torch.tensor([-2.0]), torch.tensor([1.5]))
    return model


@pytest.mark.parametrize("hidden,term", [([16], False), ([16], True), ([12, 12], True)])
def test_fused_and_chunked_rollouts_equal_the_reference_to_the_bit(hidden, term):
    torch.manual_seed(0)
    model = _trained_looking(WorldModel(OBS, ACT, hidden, termination_head=term), OBS)
    s, a = torch.randn(300, OBS), torch.randn(300, ACT)
    ref, fused = model.step(s, a), model.rollout_step()(s, a)
    assert torch.equal(ref.next_obs, fused.next_obs) and torch.equal(ref.reward, fused.reward)
    assert (ref.p_term is None) == (not term) and (not term or torch.equal(ref.p_term,
                                                                           fused.p_term))
    actor, critic = Actor(OBS, ACT, [16], LOW, HIGH), Critic(OBS, ACT, [16])
    acts = torch.rand(300, 4, ACT) * 2 - 1
    one = imagined_return(model, s, GAMMA, 4, actions=acts, value=StateValue(actor, critic),
                          rows=10**6)
    chunked = imagined_return(model, s, GAMMA, 4, actions=acts,
                              value=StateValue(actor, critic), rows=64)
    assert torch.equal(one, chunked)


@pytest.mark.parametrize("hidden,term", [([16], False), ([16], True), ([12, 12], True)])
def test_feature_major_rollout_is_the_same_function(hidden, term):
    torch.manual_seed(0)
    model = _trained_looking(WorldModel(OBS, ACT, hidden, termination_head=term), OBS)
    s, acts = torch.randn(300, OBS), torch.rand(300, 5, ACT) * 2 - 1
    ref = imagine(model, s, GAMMA, 5, actions=acts)
    fast = imagine_fast(model, s, GAMMA, 5, acts, rows=128)
    assert torch.allclose(fast.reward, ref.reward, rtol=1e-5, atol=1e-5)
    assert torch.allclose(fast.last_obs, ref.last_obs, rtol=1e-5, atol=1e-5)
    assert torch.equal(fast.alive, ref.alive)
    assert not term or 0 < ref.alive.sum() < 300     # some rollouts predicted to terminate


def test_fast_scores_equal_exact_ones_up_to_rounding(nets):
    actor, actor_t, critic, model, low, high = nets
    _trained_looking(model, OBS)
    s = torch.randn(6, OBS)
    seqs = sample_sequences(6, 64, 3, low, high, torch.Generator().manual_seed(0))
    for value in (StateValue(actor_t, critic), None):
        exact = score_sequences(s, seqs, model, GAMMA, value)
        fast = score_sequences(s, seqs, model, GAMMA, value, fast=True)
        assert torch.allclose(fast, exact, rtol=1e-5, atol=1e-5)
        assert torch.equal(fast.argmax(1), exact.argmax(1))


def test_plan_precision_fast_gives_the_exact_labels_on_a_plain_problem(nets):
    actor, actor_t, critic, model, *_ = nets
    _trained_looking(model, OBS)
    s = torch.randn(16, OBS)
    labels = {}
    for precision in ("exact", "fast"):
        out = plan(s, settings(4, 64, sampling="mixed", precision=precision), model, actor,
                   actor_t, critic, torch.Generator().manual_seed(1))
        labels[precision] = out.action
    assert torch.equal(labels["exact"], labels["fast"])


# -- the agent's use of the planner ----------------------------------------------------------
@pytest.mark.parametrize("plan_every,plans_per_step", [(1, 4), (2, 2), (4, 1), (3, 2)])
def test_plan_every_shares_labels_within_an_env_step(plan_every, plans_per_step, monkeypatch):
    from gtmbmf_ros.core.agent import Agent
    from gtmbmf_ros.core.config import Config
    cfg = Config()
    cfg.model.actor_hidden = cfg.model.critic_hidden = [16]
    cfg.model.model_hidden = [16]
    cfg.learn.batch_size, cfg.learn.learning_starts, cfg.learn.updates_per_step = 32, 32, 4
    cfg.planner.num_samples, cfg.planner.plan_batch = 8, 8
    cfg.planner.plan_every = plan_every
    agent = Agent(3, 1, np.array([-1.0], np.float32), np.array([1.0], np.float32), cfg, 0)
    rng = np.random.default_rng(0)
    for _ in range(64):
        o = rng.normal(size=3).astype(np.float32)
        agent.observe(o, np.zeros(1, np.float32), 0.0, o, False, False)
    agent.schedule.set(stage=2, horizon=2)
    planned, fitted = [], []
    plan_fn, step_fn = agent.plan, ddpg_module.imitation_step

    def spy_plan(states):
        planned.append(states)
        return plan_fn(states)

    def spy_step(actor, opt, states, labels):
        fitted.append((states, labels))
        return step_fn(actor, opt, states, labels)

    agent.plan = spy_plan
    monkeypatch.setattr(ddpg_module, "imitation_step", spy_step)
    for step in range(2):
        agent.update()
        assert len(planned) == plans_per_step * (step + 1)        # never across env steps
    assert len(fitted) == 8
    for i, (states, labels) in enumerate(fitted[:4]):             # one env step's updates
        first = fitted[i - i % plan_every]
        assert states is first[0] and labels is first[1]


def test_label_memory_fits_the_last_planner_calls_together(monkeypatch):
    from gtmbmf_ros.core.agent import Agent
    from gtmbmf_ros.core.config import Config
    cfg = Config()
    cfg.model.actor_hidden = cfg.model.critic_hidden = [16]
    cfg.model.model_hidden = [16]
    cfg.learn.batch_size, cfg.learn.learning_starts, cfg.learn.updates_per_step = 32, 32, 4
    cfg.planner.num_samples, cfg.planner.plan_batch = 8, 8
    cfg.planner.plan_every, cfg.planner.label_memory = 4, 3
    agent = Agent(3, 1, np.array([-1.0], np.float32), np.array([1.0], np.float32), cfg, 0)
    rng = np.random.default_rng(0)
    for _ in range(64):
        o = rng.normal(size=3).astype(np.float32)
        agent.observe(o, np.zeros(1, np.float32), 0.0, o, False, False)
    agent.schedule.set(stage=2, horizon=2)
    planned, fitted = [], []
    plan_fn, step_fn = agent.plan, ddpg_module.imitation_step

    def spy_plan(states):
        out = plan_fn(states)
        planned.append((states, out.action))
        return out

    def spy_step(actor, opt, states, labels):
        fitted.append((states, labels))
        return step_fn(actor, opt, states, labels)

    agent.plan = spy_plan
    monkeypatch.setattr(ddpg_module, "imitation_step", spy_step)
    for _ in range(5):
        agent.update()
    assert len(planned) == 5 and len(fitted) == 20
    for step in range(5):                 # every update of env step `step` fits calls
        want = planned[max(0, step - 2):step + 1]           # step-2 .. step, oldest first
        for states, labels in fitted[4 * step:4 * step + 4]:
            assert torch.equal(states, torch.cat([s for s, _ in want]))
            assert torch.equal(labels, torch.cat([a for _, a in want]))
    agent.schedule.set(stage=3, horizon=0)       # leaving imitation forgets the labels
    agent.update()
    agent.schedule.set(stage=2, horizon=2)
    agent.update()
    assert len(planned) == 6 and torch.equal(fitted[-1][1], planned[-1][1])


@pytest.mark.parametrize("twin", [False, True])
def test_feature_major_value_is_the_same_function(twin):
    torch.manual_seed(0)
    actor, critic = Actor(OBS, ACT, [16, 8], LOW, HIGH), Critic(OBS, ACT, [16, 8], twin=twin)
    s = torch.randn(50, OBS)
    v = StateValue(actor, critic)
    with torch.no_grad():
        assert torch.allclose(v.feature_major()(s.t().contiguous()), v(s), rtol=1e-5, atol=1e-6)


def test_bf16_value_rounds_only_its_hidden_layers():
    torch.manual_seed(0)
    actor = Actor(OBS, ACT, [64, 64], LOW, HIGH)
    critic = Critic(OBS, ACT, [64, 64, 64], twin=True)
    s = torch.randn(200, OBS)
    v = StateValue(actor, critic)
    fm = v.feature_major(torch.bfloat16)
    for mlp in (fm.actor, *fm.critics):
        dtypes = [w.dtype for w, _ in mlp.layers]
        assert dtypes[0] == dtypes[-1] == torch.float32
        assert dtypes[1:-1] and all(d == torch.bfloat16 for d in dtypes[1:-1])
    with torch.no_grad():
        ref, got = v(s), fm(s.t().contiguous())
    assert got.dtype == torch.float32
    assert torch.allclose(got, ref, rtol=2e-2, atol=2e-2)
    assert not torch.equal(got, ref)          # it did round: bfloat16 ran, not float32


def test_plan_precision_bf16_scores_are_close_to_exact(nets):
    actor, actor_t, critic, model, low, high = nets
    _trained_looking(model, OBS)
    s = torch.randn(6, OBS)
    seqs = sample_sequences(6, 64, 3, low, high, torch.Generator().manual_seed(0))
    value = StateValue(actor_t, critic)
    exact = score_sequences(s, seqs, model, GAMMA, value)
    bf16 = score_sequences(s, seqs, model, GAMMA, value, fast=True, value_dtype=torch.bfloat16)
    assert torch.allclose(bf16, exact, rtol=1e-2, atol=1e-2)
    out = plan(s, settings(3, 64, precision="bf16", keep_samples=True), model, actor, actor_t,
               critic, torch.Generator().manual_seed(0))
    best = out.scores.argmax(1)
    assert torch.equal(out.action, out.sequences[torch.arange(6), best, 0])


def _layer_norm_critic(twin: bool) -> Critic:
    critic = Critic(OBS, ACT, [16, 8], twin=twin, layer_norm=True)
    with torch.no_grad():       # an affine that is not the identity, as after training
        for m in critic.modules():
            if isinstance(m, torch.nn.LayerNorm):
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.3, 0.3)
    return critic


@pytest.mark.parametrize("twin", [False, True])
def test_feature_major_value_with_layer_norm_is_the_same_function(twin):
    torch.manual_seed(0)
    actor, critic = Actor(OBS, ACT, [16, 8], LOW, HIGH), _layer_norm_critic(twin)
    s = torch.randn(50, OBS) * 3
    v = StateValue(actor, critic)
    with torch.no_grad():
        ref = v(s)
        assert torch.allclose(v.feature_major()(s.t().contiguous()), ref, rtol=1e-5, atol=1e-6)
        got = v.feature_major(torch.bfloat16)(s.t().contiguous())
    assert torch.allclose(got, ref, rtol=2e-2, atol=2e-2) and not torch.equal(got, ref)
    # without its LayerNorms the same weights are another function: the norm did run
    plain = Critic(OBS, ACT, [16, 8], twin=twin)
    plain.load_state_dict({k.replace("net.3.", "net.2.").replace("net2.3.", "net2.2.")
                           .replace("net.6.", "net.4.").replace("net2.6.", "net2.4."): w
                           for k, w in critic.state_dict().items()
                           if not any(f".{i}." in k for i in (1, 4))})
    with torch.no_grad():
        assert not torch.allclose(StateValue(actor, plain)(s), ref, atol=1e-3)


def test_feature_major_mlp_refuses_layers_it_does_not_compute():
    from gtmbmf_ros.core.networks import FeatureMajorMLP
    for net in (torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.Tanh(), torch.nn.Linear(4, 1)),
                torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.LayerNorm(4),
                                    torch.nn.Linear(4, 1))):
        with pytest.raises(TypeError, match="expects Linear"):
            FeatureMajorMLP(net)


def _deep_nets(sac: bool = False):
    """Networks with hidden-to-hidden layers (where bf16 rounds) and a trained-looking model."""
    from gtmbmf_ros.core.networks import GaussianActor, SoftStateValue
    torch.manual_seed(3)
    low, high = torch.tensor(LOW), torch.tensor(HIGH)
    actor = (GaussianActor if sac else Actor)(OBS, ACT, [64, 64], low, high)
    critic = Critic(OBS, ACT, [64, 64], twin=True)
    with torch.no_grad():       # values of a few units, as a trained critic's, not ~0
        critic.net[-1].weight.mul_(30.0)
        critic.net2[-1].weight.mul_(30.0)
    model = _trained_looking(WorldModel(OBS, ACT, [32], termination_head=False), OBS)
    value = SoftStateValue(actor, critic, 0.2) if sac else StateValue(actor, critic)
    return actor, critic, model, value, low, high


@pytest.mark.parametrize("sac", [False, True])
def test_bf16_rescore_replaces_the_shortlist_by_float32_scores(sac):
    actor, critic, model, value, low, high = _deep_nets(sac)
    s = torch.randn(8, OBS)
    seqs = sample_sequences(8, 64, 3, low, high, torch.Generator().manual_seed(0))
    fast = score_sequences(s, seqs, model, GAMMA, value, fast=True)
    bf16 = score_sequences(s, seqs, model, GAMMA, value, fast=True, value_dtype=torch.bfloat16)
    assert not torch.allclose(bf16, fast, rtol=0, atol=1e-4)      # bf16 did round
    m = 5
    got = score_sequences(s, seqs, model, GAMMA, value, fast=True,
                          value_dtype=torch.bfloat16, rescore=m)
    top = bf16.topk(m, dim=1).indices
    short = torch.zeros_like(bf16, dtype=torch.bool).scatter_(1, top, True)
    assert torch.allclose(got[short], fast[short], rtol=1e-5, atol=1e-5)
    assert torch.equal(got[~short], bf16[~short])
    every = score_sequences(s, seqs, model, GAMMA, value, fast=True,
                            value_dtype=torch.bfloat16, rescore=64)
    assert torch.allclose(every, fast, rtol=1e-5, atol=1e-5)
    assert torch.equal(every.argmax(1), fast.argmax(1))
    # exact / fast precision ignore it: nothing was rounded
    assert torch.equal(score_sequences(s, seqs, model, GAMMA, value, fast=True, rescore=m), fast)


def test_bf16_rescore_gives_back_fasts_labels():
    actor, critic, model, value, low, high = _deep_nets()
    s = torch.randn(64, OBS)
    k = 128

    def labels(**kw):
        out = plan(s, settings(3, k, **kw), model, actor, actor, critic,
                   torch.Generator().manual_seed(1))
        return out.action
    fast, bf16 = labels(precision="fast"), labels(precision="bf16")
    rescored = labels(precision="bf16", rescore=8)
    same = lambda a: int((a == fast).all(1).sum())      # noqa: E731
    assert same(bf16) < 64                              # bf16 alone moves labels here
    assert same(rescored) > same(bf16) and same(rescored) >= 62
    assert torch.equal(labels(precision="bf16", rescore=k), fast)
    with pytest.raises(ValueError, match="rescore >= 0"):
        settings(3, k, rescore=-1)


def test_plan_rescore_is_a_live_knob_that_reaches_the_settings():
    from gtmbmf_ros.core.config import Config, ConfigError, spec_by_name
    assert not spec_by_name()["plan_rescore"].read_only
    cfg = Config()
    assert cfg.planner.plan_rescore == 0
    cfg.set_flat("plan_rescore", 8)
    assert PlannerSettings.from_config(cfg, 3, LOW, HIGH).rescore == 8
    with pytest.raises(ConfigError):
        cfg.set_flat("plan_rescore", -1)
    assert cfg.planner.plan_rescore == 8
