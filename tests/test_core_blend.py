"""blend_horizon: stage 2's actor loss moving from imitation to the learner's own loss as H
falls (core/blend.py), on toy problems whose answers are known."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from gtmbmf_ros.core import blend, ddpg
from gtmbmf_ros.core.agent import Agent
from gtmbmf_ros.core.blend import blend_weight, blended_step
from gtmbmf_ros.core.networks import Actor

from test_core_learning_units import drive, small_cfg

LOW, HIGH = np.array([-2.0], np.float32), np.array([2.0], np.float32)


def test_weight_falls_with_the_horizon_and_zero_means_imitation_only():
    assert [blend_weight(h, 10) for h in (20, 10, 5, 1, 0)] == [1.0, 1.0, 0.5, 0.1, 0.0]
    assert blend_weight(3, 0) == 1.0 and blend_weight(1, 0) == 1.0


def fit(weight: float, steps: int = 300) -> float:
    """Train a small actor on the blended loss where the labels say -1 and a toy critic
    Q(s, a) = -(a - 1)^2 - 10 says +1; return its mean action."""
    torch.manual_seed(0)
    actor = Actor(2, 1, [32], torch.tensor(LOW), torch.tensor(HIGH))
    opt = ddpg.adam(actor.parameters(), 3e-3)
    obs = torch.randn(64, 2)
    labels = torch.full((64, 1), -1.0)
    half = torch.tensor([2.0])

    def ascend_q():
        q = -(actor(obs)[:, 0] - 1.0).pow(2) - 10.0
        return -q.mean(), q

    for _ in range(steps):
        out = blended_step(actor, opt, obs, labels, half, weight, ascend_q)
    assert ("actor_loss" in out) == (weight < 1.0)
    with torch.no_grad():
        return float(actor(obs).mean())


def test_the_blend_follows_the_labels_at_weight_one_and_the_critic_at_zero():
    imitate, ascend, half_way = fit(1.0), fit(0.0), fit(0.5)
    assert imitate == pytest.approx(-1.0, abs=0.05)
    assert ascend == pytest.approx(1.0, abs=0.05)
    assert imitate + 0.2 < half_way < ascend - 0.2     # a trade-off, neither teacher alone


def test_the_critic_term_is_scale_free():
    """Normalising by mean |Q| makes the trade-off independent of the reward scale: the same
    weight lands at the same action when Q is 100x larger."""
    def fit_scaled(scale: float) -> float:
        torch.manual_seed(0)
        actor = Actor(2, 1, [32], torch.tensor(LOW), torch.tensor(HIGH))
        opt = ddpg.adam(actor.parameters(), 3e-3)
        obs = torch.randn(64, 2)

        def ascend_q():
            q = scale * (-(actor(obs)[:, 0] - 1.0).pow(2) - 10.0)
            return -q.mean(), q
        for _ in range(300):
            blended_step(actor, opt, obs, torch.full((64, 1), -1.0), torch.tensor([2.0]), 0.5,
                         ascend_q)
        with torch.no_grad():
            return float(actor(obs).mean())
    assert fit_scaled(1.0) == pytest.approx(fit_scaled(100.0), abs=0.05)


@pytest.mark.parametrize("learner", ["ddpg", "sac"])
def test_agent_blends_in_stage_2_by_the_live_horizon(learner):
    cfg = small_cfg()
    cfg.learn.learner = learner
    cfg.schedule.horizon, cfg.schedule.reduce_every, cfg.schedule.blend_horizon = 3, 2, 4
    agent = Agent(3, 1, LOW, HIGH, cfg, 0)
    drive(agent, 40)                    # stage 1 ends: stage 2 at H 3
    assert agent.schedule.imitating and agent.schedule.horizon == 3
    drive(agent, 5, seed=1, episode_len=1000)
    losses = agent.last_losses
    assert losses["imitation_weight"] == pytest.approx(0.75)
    assert "imitation_loss" in losses and "actor_loss" in losses
    agent.set_param("blend_horizon", 0)     # live: imitation alone again
    drive(agent, 2, seed=2, episode_len=1000)
    assert "imitation_weight" not in agent.last_losses and "actor_loss" not in agent.last_losses


def test_q_filter_keeps_the_labels_the_critic_rates_above_the_actor():
    """A toy critic Q(s, a) = -(a - s0)^2 prefers actions near s0; the actor outputs ~0. A
    label is kept exactly when it is nearer s0 than the actor's own action."""
    torch.manual_seed(0)
    actor = Actor(2, 1, [8], torch.tensor(LOW), torch.tensor(HIGH))
    with torch.no_grad():
        for p in actor.parameters():
            p.zero_()                       # mu(s) = 0 for every state
    states = torch.tensor([[1.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0]])
    labels = torch.tensor([[0.8], [-0.5], [-1.5], [1.0]])

    def q(s, a):
        return -(a[:, 0] - s[:, 0]).pow(2)
    keep = blend.q_filter(actor, q, states, labels)
    assert keep.tolist() == [1.0, 0.0, 1.0, 0.0]


def test_filtered_rows_get_no_imitation_gradient():
    """With every row filtered out and weight 1 the step leaves the actor as it was; with the
    rows kept it moves it toward the labels."""
    def step(keep):
        torch.manual_seed(0)
        actor = Actor(2, 1, [8], torch.tensor(LOW), torch.tensor(HIGH))
        before = [p.detach().clone() for p in actor.parameters()]
        opt = ddpg.adam(actor.parameters(), 1e-2)
        out = blended_step(actor, opt, torch.randn(16, 2), torch.full((16, 1), 1.5),
                           torch.tensor([2.0]), 1.0, None, keep)
        moved = sum(float((p.detach() - b).abs().sum()) for p, b in zip(actor.parameters(), before))
        return out, moved
    out, moved = step(torch.zeros(16))
    assert moved == 0.0 and out["labels_kept"] == 0.0
    out, moved = step(torch.ones(16))
    assert moved > 0.0 and out["labels_kept"] == 1.0


@pytest.mark.parametrize("learner", ["ddpg", "sac"])
def test_agent_filters_labels_in_stage_2(learner):
    cfg = small_cfg()
    cfg.learn.learner = learner
    cfg.schedule.horizon, cfg.schedule.reduce_every, cfg.schedule.q_filter = 3, 2, True
    agent = Agent(3, 1, LOW, HIGH, cfg, 0)
    drive(agent, 40)
    assert agent.schedule.imitating
    drive(agent, 5, seed=1, episode_len=1000)
    kept = agent.last_losses["labels_kept"]
    assert 0.0 <= kept <= 1.0 and "actor_loss" not in agent.last_losses   # no blend: no RL term
    agent.set_param("q_filter", False)      # live: the paper's loss again
    drive(agent, 2, seed=2, episode_len=1000)
    assert "labels_kept" not in agent.last_losses


def test_normalised_step_is_the_blend_at_weight_zero():
    """Stage 3's step after a blend: the same parameter change as blended_step at w = 0, i.e.
    DDPG's gradient scaled by DPG_SCALE / mean |Q| (plain SGD, so the change is the gradient)."""
    def change(step) -> list[torch.Tensor]:
        torch.manual_seed(0)
        actor = Actor(2, 1, [16], torch.tensor(LOW), torch.tensor(HIGH))
        before = [p.detach().clone() for p in actor.parameters()]
        opt = torch.optim.SGD(actor.parameters(), lr=1.0)
        obs = torch.randn(32, 2)
        step(actor, opt, obs, lambda: -50.0 * (actor(obs)[:, 0] - 1.0).pow(2) - 300.0)
        return [p.detach() - b for p, b in zip(actor.parameters(), before)]

    def plain(actor, opt, obs, q):
        loss = -q().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    def carried_on(actor, opt, obs, q):
        values = q()
        assert blend.normalised_step(actor, opt, -values.mean(), values) > 0

    def blended(actor, opt, obs, q):
        def ascend_q():
            values = q()
            return -values.mean(), values
        blended_step(actor, opt, obs, torch.zeros(32, 1), torch.tensor([2.0]), 0.0, ascend_q)

    with torch.no_grad():
        torch.manual_seed(0)
        actor = Actor(2, 1, [16], torch.tensor(LOW), torch.tensor(HIGH))
        q = -50.0 * (actor(torch.randn(32, 2))[:, 0] - 1.0).pow(2) - 300.0
    scale = blend.DPG_SCALE / float(q.abs().mean())
    for a, b, c in zip(change(plain), change(carried_on), change(blended)):
        torch.testing.assert_close(b, scale * a)
        torch.testing.assert_close(c, b)


@pytest.mark.parametrize("learner", ["ddpg", "sac"])
@pytest.mark.parametrize("blend_horizon", [0, 4])
def test_stage_3_keeps_the_blends_loss_only_after_a_blend(monkeypatch, learner, blend_horizon):
    """With blend_horizon on, stage 3's actor steps go through normalised_step (the blend's
    H = 0 end); without it, and in stage 1 in either case, they are the learner's plain loss
    (the paper's DDPG)."""
    from gtmbmf_ros.core import agent as agent_module
    calls = []
    real = agent_module.normalised_step
    monkeypatch.setattr(agent_module, "normalised_step",
                        lambda *a: calls.append(1) or real(*a))
    cfg = small_cfg()
    cfg.learn.learner = learner
    cfg.schedule.horizon, cfg.schedule.reduce_every = 1, 1
    cfg.schedule.blend_horizon = blend_horizon
    agent = Agent(3, 1, LOW, HIGH, cfg, 0)
    drive(agent, 39)                   # stage 1 (one 40-step episode), actor steps from 32
    assert agent.schedule.stage == 1 and "actor_loss" in agent.last_losses
    assert not calls                   # no blend has come before stage 1
    drive(agent, 81, seed=1)           # the rest of stage 1, one H 1 episode, then stage 3
    assert agent.schedule.stage == 3 and "actor_loss" in agent.last_losses
    assert bool(calls) == bool(blend_horizon)




@pytest.mark.parametrize("blend_horizon", [0, 4])
def test_sac_tunes_alpha_in_stages_1_and_3_with_or_without_a_blend(blend_horizon):
    """Stages 1 and 3 have SAC's actor loss, entropy term included, whether or not a blend
    is configured (after one it is only rescaled), so alpha tunes there in both cases."""
    cfg = small_cfg()
    cfg.learn.learner = "sac"
    cfg.schedule.horizon, cfg.schedule.reduce_every = 1, 1
    cfg.schedule.blend_horizon = blend_horizon
    agent = Agent(3, 1, LOW, HIGH, cfg, 0)
    drive(agent, 39)                   # stage 1 tunes alpha as SAC alone does
    assert agent.schedule.stage == 1 and agent.alpha < 1.0 and "alpha_loss" in agent.last_losses
    drive(agent, 81, seed=1)           # the rest of stage 1, one H 1 episode, then stage 3
    assert agent.schedule.stage == 3
    before = agent.alpha
    drive(agent, 5, seed=1, episode_len=1000)
    assert agent.schedule.stage == 3
    assert agent.alpha != before
    assert {"alpha_loss", "entropy"} <= set(agent.last_losses)


@pytest.mark.parametrize("blend_horizon, tuned", [(0, False), (3, False), (4, True)])
def test_sac_tunes_alpha_in_stage_2_only_while_its_entropy_term_is_in(blend_horizon, tuned):
    """Under the blend, SAC's policy loss (with its alpha log pi term) enters stage 2's actor
    loss at w < 1, so alpha tunes there; at w = 1 (H >= blend_horizon, or no blend) the loss
    is imitation alone and alpha is held."""
    cfg = small_cfg()
    cfg.learn.learner = "sac"
    cfg.schedule.horizon, cfg.schedule.reduce_every = 3, 2
    cfg.schedule.blend_horizon = blend_horizon
    agent = Agent(3, 1, LOW, HIGH, cfg, 0)
    drive(agent, 40)
    assert agent.schedule.imitating and agent.schedule.horizon == 3
    before = agent.alpha
    drive(agent, 5, seed=1, episode_len=1000)
    assert agent.schedule.imitating
    assert (agent.alpha != before) == tuned
    assert ("alpha_loss" in agent.last_losses) == tuned
