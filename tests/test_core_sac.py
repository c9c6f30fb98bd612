"""learner=sac: the squashed Gaussian actor, SAC's losses, entropy tuning, the soft terminal
value, imitation in stage 2, checkpoints, config and the policy node's path (no ROS)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from gtmbmf_ros.core import sac
from gtmbmf_ros.core.agent import Agent
from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.config import Config, load_config
from gtmbmf_ros.core.networks import Critic, GaussianActor, SoftStateValue, StateValue, WorldModel
from gtmbmf_ros.core.params_file import check_start
from gtmbmf_ros.core.planner import PlannerSettings, plan
from gtmbmf_ros.core.policy import RemotePolicy, actor_meta
from gtmbmf_ros.core.replay_buffer import Batch
from gtmbmf_ros.core.resume import check_compatible
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.core.run_dir import SessionError
from gtmbmf_ros.core.spec import ConfigError
from gtmbmf_ros.core.trainer import Trainer
from gtmbmf_ros.wire import load_schema

from test_core_learning_units import drive, small_cfg

LOW, HIGH = np.array([-2.0], np.float32), np.array([2.0], np.float32)


def sac_agent(seed=0, **learn) -> Agent:
    cfg = small_cfg(**learn)
    cfg.learn.learner = "sac"
    return Agent(3, 1, LOW, HIGH, cfg, seed)


def test_log_prob_is_the_squashed_gaussian_density():
    """sample()'s log pi equals torch.distributions' tanh-transformed Normal, in [-1, 1]^A."""
    torch.manual_seed(0)
    actor = GaussianActor(4, 2, [16], [-2.0, 0.0], [2.0, 1.0])
    obs = torch.randn(64, 4)
    eps = torch.randn(64, 2)
    a, log_prob = actor.sample(obs, eps)
    mean, log_std = actor.mean_log_std(obs)
    dist = torch.distributions.TransformedDistribution(
        torch.distributions.Normal(mean, log_std.exp()),
        [torch.distributions.TanhTransform(cache_size=1)])
    u = mean + log_std.exp() * eps
    squashed = torch.tanh(u)
    want = dist.log_prob(squashed).sum(-1)
    torch.testing.assert_close(log_prob, want, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(a, squashed * actor.scale + actor.bias)
    assert (a[:, 1] >= 0).all() and (a[:, 1] <= 1).all()
    # forward is the mean action, and mode_log_prob is sample at eps = 0
    m, lp = actor.mode_log_prob(obs)
    torch.testing.assert_close(m, actor(obs))
    torch.testing.assert_close(lp, actor.sample(obs, torch.zeros(64, 2))[1])


def test_soft_backup_on_a_fixed_example():
    r = torch.tensor([1.0, 2.0, -0.5])
    d = torch.tensor([0.0, 1.0, 0.0])
    q = torch.tensor([10.0, 5.0, -3.0])
    lp = torch.tensor([-1.0, 0.5, 2.0])
    got = sac.soft_backup(r, d, q, lp, alpha=0.2, gamma=0.9)
    want = torch.tensor([1.0 + 0.9 * (10.0 + 0.2), 2.0, -0.5 + 0.9 * (-3.0 - 0.4)])
    torch.testing.assert_close(got, want)


def test_soft_td_target_draws_from_the_online_policy_and_takes_the_smaller_head():
    torch.manual_seed(1)
    actor = GaussianActor(3, 1, [8], [-1.0], [1.0])
    critic_t = Critic(3, 1, [8], twin=True)
    n = 16
    batch = Batch(obs=torch.randn(n, 3), action=torch.rand(n, 1), reward=torch.randn(n),
                  next_obs=torch.randn(n, 3), terminated=(torch.rand(n) < 0.3).float())
    torch.manual_seed(7)
    got = sac.soft_td_target(batch, actor, critic_t, alpha=0.3, gamma=0.95)
    torch.manual_seed(7)
    with torch.no_grad():
        eps = torch.randn(n, 1)
        a, lp = actor.sample(batch.next_obs, eps)
        q1, q2 = critic_t.heads(batch.next_obs, a)
        want = batch.reward + (1 - batch.terminated) * 0.95 * (torch.minimum(q1, q2) - 0.3 * lp)
    torch.testing.assert_close(got, want)
    assert not torch.allclose(q1, q2)   # the min is a real choice here


def test_entropy_step_moves_alpha_towards_the_target_entropy():
    target = sac.target_entropy(1)
    assert target == -1.0
    for entropy, direction in ((0.5, -1), (-2.5, +1)):     # above the target: alpha falls
        log_alpha = torch.zeros((), requires_grad=True)
        opt = torch.optim.Adam([log_alpha], lr=0.01)
        log_prob = torch.full((32,), -entropy)
        for _ in range(20):
            sac.alpha_step(log_alpha, opt, log_prob, target)
        assert direction * log_alpha.item() > 0.1, (entropy, log_alpha.item())
    log_alpha = torch.zeros((), requires_grad=True)         # at the target: no push
    opt = torch.optim.SGD([log_alpha], lr=1.0)
    sac.alpha_step(log_alpha, opt, torch.full((8,), 1.0), target)
    assert log_alpha.item() == 0.0


def test_tuning_closes_in_on_the_target_entropy_on_a_bandit():
    """SAC's actor and alpha steps together on a one-state bandit with a sharp fixed Q: alpha
    falls from 1 and the policy's entropy ends near -dim(A) (it starts far above it)."""
    torch.manual_seed(0)

    class PeakedQ(Critic):
        def value(self, obs, act):
            return -20.0 * (act - 0.3).pow(2).sum(-1)

    actor = GaussianActor(1, 1, [16], [-1.0], [1.0])
    critic = PeakedQ(1, 1, [4])
    opt = torch.optim.Adam(actor.parameters(), lr=1e-2)
    log_alpha = torch.zeros((), requires_grad=True)
    opt_alpha = torch.optim.Adam([log_alpha], lr=1e-2)
    obs = torch.ones(64, 1)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)            # 400 tiny steps: about 1 s on one core
    try:
        start = -actor.sample(obs)[1].mean().item()
        for _ in range(400):
            _, lp = sac.policy_step(actor, critic, opt, obs, log_alpha.exp().item())
            sac.alpha_step(log_alpha, opt_alpha, lp, -1.0)
        with torch.no_grad():
            entropy = -actor.sample(torch.ones(4096, 1))[1].mean().item()
    finally:
        torch.set_num_threads(threads)
    assert start > 0.0, start
    assert abs(entropy - (-1.0)) < 0.2, (start, entropy, log_alpha.exp().item())
    assert log_alpha.exp().item() < 0.5


def test_imitation_brings_the_mean_action_to_the_labels():
    torch.manual_seed(0)
    actor = GaussianActor(3, 1, [32, 32], [-2.0], [2.0])
    opt = torch.optim.Adam(actor.parameters(), lr=1e-3)
    obs = torch.randn(128, 3)
    labels = (1.5 * torch.tanh(obs[:, :1] - obs[:, 1:2])).detach()
    first = sac.imitation_step(actor, opt, obs, labels)
    for _ in range(400):
        last = sac.imitation_step(actor, opt, obs, labels)
    assert last < 0.05 * first, (first, last)
    with torch.no_grad():
        assert (actor(obs) - labels).abs().mean() < 0.1


def test_the_planner_scores_with_the_soft_value():
    """H = 1: each score is r_hat(s, a) + gamma (min Q'(s1, m) - alpha log pi(m|s1)), m the
    mean action at s1; fast precision gives the same to float rounding."""
    torch.manual_seed(0)
    actor = GaussianActor(3, 1, [16], [-2.0], [2.0])
    critic_t = Critic(3, 1, [16], twin=True)
    model = WorldModel(3, 1, [16])
    states = torch.randn(5, 3)
    alpha = 0.7
    value = SoftStateValue(actor, critic_t, alpha)
    settings = PlannerSettings(1, 6, 0.9, [-2.0], [2.0], keep_samples=True)
    out = plan(states, settings, model, actor, actor, critic_t, torch.Generator().manual_seed(3),
               value=value)
    with torch.no_grad():
        s = states.unsqueeze(1).expand(5, 6, 3).reshape(30, 3)
        a = out.sequences[:, :, 0].reshape(30, 1)
        s1, r, _ = model.step(s, a)
        m, lp = actor.mode_log_prob(s1)
        soft = torch.minimum(*critic_t.heads(s1, m)) - alpha * lp
        want = (r + 0.9 * soft).view(5, 6)
        hard = (r + 0.9 * StateValue(actor, critic_t)(s1)).view(5, 6)
    torch.testing.assert_close(out.scores, want)
    assert not torch.allclose(out.scores, hard)
    fast = PlannerSettings(1, 6, 0.9, [-2.0], [2.0], keep_samples=True, precision="fast")
    out_fast = plan(states, fast, model, actor, actor, critic_t,
                    torch.Generator().manual_seed(3), value=value)
    torch.testing.assert_close(out_fast.scores, want, rtol=1e-5, atol=1e-5)


def test_agent_plans_with_its_alpha_and_holds_alpha_while_imitating():
    a = sac_agent()
    assert a.actor_t is a.actor and a.critic.net2 is not None   # no target actor, twin Q
    with torch.no_grad():
        a.log_alpha.fill_(math.log(0.25))
    states = torch.randn(4, 3)
    gen = a.gen.get_state()
    got = a.plan(states)
    a.gen.set_state(gen)
    settings = PlannerSettings.from_config(a.cfg, a.schedule.horizon, a.low, a.high)
    want = plan(states, settings, a.model, a.actor, a.actor, a.critic_t, a.gen,
                value=SoftStateValue(a.actor, a.critic_t, 0.25))
    torch.testing.assert_close(got.best_score, want.best_score)
    # stage 1 tunes alpha; stage 2 (imitation) holds it; the critic target moves by tau
    b = sac_agent()
    drive(b, 40)                       # one 40-step episode: stage 1, 8 updates
    assert b.schedule.imitating
    held = b.alpha
    assert held < 1.0                  # entropy above -1 at the start: alpha fell
    critic_before = [p.clone() for p in b.critic_t.parameters()]
    drive(b, 10, seed=1, episode_len=1000)
    assert b.alpha == held and "imitation_loss" in b.last_losses
    assert b.last_losses["alpha"] == held and "alpha_loss" not in b.last_losses
    assert all(not torch.equal(x, y) for x, y in zip(critic_before, b.critic_t.parameters()))


def test_soft_target_update_moves_only_the_critic_target_by_tau():
    a = sac_agent(tau=0.1)
    drive(a, 40)
    crit_t = [p.clone() for p in a.critic_t.parameters()]
    a.update()
    crit = list(a.critic.parameters())
    for old, new, src in zip(crit_t, a.critic_t.parameters(), crit):
        torch.testing.assert_close(new, 0.9 * old + 0.1 * src)


def test_checkpoint_records_the_learner_and_resume_checks_it(tmp_path):
    a = sac_agent()
    drive(a, 50)
    state = a.state_dict()
    b = sac_agent(seed=5)
    b.load_state_dict(state)
    assert b.alpha == a.alpha and b.opt_alpha.state_dict()["state"]
    s = torch.randn(6, 3)
    assert torch.equal(a.actor(s), b.actor(s))

    class Spaces:
        obs_dim, act_dim = 3, 1

    def payload(**learn):
        cfg = small_cfg(**learn)
        from gtmbmf_ros.core.config import to_dict
        return {"config": to_dict(cfg), "env": {"obs_dim": 3, "act_dim": 1},
                "agent": {"buffer": {"data": {}}}}, cfg

    ddpg_ckpt, ddpg_cfg = payload()
    sac_cfg = small_cfg()
    sac_cfg.learn.learner = "sac"
    with pytest.raises(SessionError, match="learner 'ddpg', this run has 'sac'"):
        check_compatible(ddpg_ckpt, Path("c.pt"), sac_cfg, Spaces)
    check_compatible(ddpg_ckpt, Path("c.pt"), ddpg_cfg, Spaces)
    old = {**ddpg_ckpt, "config": {**ddpg_ckpt["config"], "learn": {
        k: v for k, v in ddpg_ckpt["config"]["learn"].items() if k != "learner"}}}
    check_compatible(old, Path("c.pt"), ddpg_cfg, Spaces)      # before the field: ddpg
    with pytest.raises(SessionError, match="learner 'ddpg'"):
        check_compatible(old, Path("c.pt"), sac_cfg, Spaces)


def test_learner_knob_is_validated_read_only_and_refuses_mve():
    with pytest.raises(ConfigError, match="learner"):
        load_config(None, {"learner": "td3"})
    cfg = load_config(None, {"learner": "sac", "algo": "mve"})
    assert "mve" in check_start(cfg, None)
    with pytest.raises(ValueError, match="does not run with algo mve"):
        Agent(3, 1, LOW, HIGH, cfg)
    assert check_start(load_config(None, {"learner": "sac"}), None) is None
    assert Config().learn.learner == "ddpg"


def test_remote_policy_acts_with_sac_weights_from_the_wire():
    a = sac_agent()
    drive(a, 50)
    schema = load_schema("actor_weights")
    state = {k: v.numpy() for k, v in a.actor_state().items()}
    msg = schema.encode({"version": 3, "meta": {**actor_meta(a), "random_phase": 0},
                         "state": state})
    w = schema.decode(msg)
    assert w["meta"]["gaussian"] == 1
    pol = RemotePolicy(LOW, HIGH, seed=0)
    pol.load(w["version"], w["meta"], w["state"])
    obs = np.array([0.3, -0.2, 0.5], np.float32)
    np.testing.assert_allclose(pol.act(obs, explore=False), a.act(obs, explore=False),
                               rtol=1e-5, atol=1e-6)
    draws = np.array([pol.act(obs, explore=True) for _ in range(200)])
    assert draws.std() > 1e-3 and (draws >= LOW).all() and (draws <= HIGH).all()
    # a ddpg actor's meta (no gaussian key) with SAC's tensors, and an unknown head: refused
    with pytest.raises(ValueError, match="deterministic actor"):
        RemotePolicy(LOW, HIGH).load(1, {**w["meta"], "gaussian": 0}, w["state"])
    with pytest.raises(Exception, match="gaussian"):
        schema.decode(schema.encode({"version": 1, "meta": {**actor_meta(a), "gaussian": 2},
                                     "state": state}))


def test_a_short_pendulum_run_with_sac_walks_every_stage_and_resumes(tmp_path):
    over = {"learner": "sac", "total_steps": 600, "eval_every": 1, "eval_episodes": 1,
            "checkpoint_every": 1, "random_steps": 100, "learning_starts": 64,
            "pretrain_episodes": 1, "horizon": 1, "reduce_every": 1, "num_samples": 8,
            "plan_batch": 16, "updates_per_step": 1, "batch_size": 32,
            "actor_hidden": [32, 32], "critic_hidden": [32, 32], "model_hidden": [32],
            "seed": 2}
    Trainer(load_config("config/pendulum.yaml", {**over, "total_steps": 400}), tmp_path,
            quiet=True).train()
    ckpt = load_checkpoint(tmp_path / "checkpoint.pt")
    assert ckpt["config"]["learn"]["learner"] == "sac" and "sac" in ckpt["agent"]
    with pytest.raises(SessionError, match="learner 'sac', this run has 'ddpg'"):
        Trainer(load_config("config/pendulum.yaml", {**over, "learner": "ddpg",
                                                     "resume": True}), tmp_path, quiet=True)
    Trainer(load_config("config/pendulum.yaml", {**over, "resume": True}), tmp_path,
            quiet=True).train()
    rows = read_csv(tmp_path / "episodes.csv")
    assert [(int(r["stage"]), int(r["horizon"])) for r in rows] == [(1, 1), (2, 1), (3, 0)]
    evals = [float(r["eval_return"]) for r in read_csv(tmp_path / "evals.csv")]
    assert len(evals) == 4 and all(np.isfinite(evals))


def test_bf16_precision_scores_with_the_soft_value():
    """precision bf16 with learner sac: the soft value's hidden layers in bfloat16, the scores
    those of exact to bfloat16's rounding (and not bit-equal: the hidden layers did change)."""
    torch.manual_seed(1)
    actor = GaussianActor(3, 1, [32, 32], [-2.0], [2.0])
    critic_t = Critic(3, 1, [32, 32], twin=True)
    model = WorldModel(3, 1, [16])
    states = torch.randn(4, 3)
    value = SoftStateValue(actor, critic_t, 0.3)
    got = {}
    for precision in ("exact", "bf16"):
        st = PlannerSettings(2, 8, 0.9, [-2.0], [2.0], keep_samples=True, precision=precision)
        got[precision] = plan(states, st, model, actor, actor, critic_t,
                              torch.Generator().manual_seed(5), value=value).scores
    torch.testing.assert_close(got["bf16"], got["exact"], rtol=2e-2, atol=2e-2)
    assert not torch.equal(got["bf16"], got["exact"])
