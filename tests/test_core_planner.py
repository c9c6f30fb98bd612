"""Planner correctness: H = 0 is the actor, batching equals brute force, terminal term exact."""
import copy
import dataclasses

import numpy as np
import pytest
import torch

from gtmbmf_ros.core.ddpg import mve_target

from gtmbmf_ros.core.networks import Actor, Critic, StateValue, WorldModel
from gtmbmf_ros.core.planner import (PlannerSettings, plan, policy_sequence, sample_sequences,
                                     score_sequences)
from gtmbmf_ros.core.replay_buffer import Batch
from gtmbmf_ros.core.rollout import imagined_return, policy_actions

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


@pytest.mark.parametrize("sampling", ["uniform", "policy", "mixed"])
def test_planner_creates_every_tensor_on_the_states_device(nets, sampling):
    # the "meta" device stands in for a GPU: a tensor made on the CPU inside the planner
    # would meet meta tensors and raise
    actor, actor_t, critic, model, *_ = nets
    nets_meta = [copy.deepcopy(m).to("meta") for m in (model, actor, actor_t, critic)]
    s = torch.randn(4, OBS, device="meta")
    out = plan(s, settings(3, 8, sampling=sampling, include_policy=True, keep_samples=True),
               *nets_meta)
    assert out.action.device.type == "meta" and out.action.shape == (4, ACT)
    assert out.scores.shape == (4, 8) and out.best_score.device.type == "meta"
    assert plan(s, settings(0, 8), *nets_meta).best_score.device.type == "meta"
