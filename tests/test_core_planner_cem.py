"""CEM and MPPI: better than random shooting at equal model evaluations on a toy problem with a
known optimum, the warm start's shift, the settings' validation, determinism."""
import numpy as np
import pytest
import torch

from gtmbmf_ros.core.agent import Agent
from gtmbmf_ros.core.config import Config, spec_by_name
from gtmbmf_ros.core.networks import Actor, Critic
from gtmbmf_ros.core.planner import PlannerSettings, plan, policy_sequence, refit, shift_plan
from gtmbmf_ros.core.spec import ConfigError

OBS, ACT, H = 3, 2, 4
LOW, HIGH = (-2.0, -1.0), (2.0, 1.0)


class QuadraticModel:
    """A world model with a known optimum: the state never moves and the reward is
    -|a - c(s)|^2, c(s) inside the action box, so the best score of any sequence is 0, reached
    only by a_t = c(s) at every step. Counts the (row, step) model evaluations it serves."""

    def __init__(self) -> None:
        self.evaluations = 0

    @staticmethod
    def target(s: torch.Tensor) -> torch.Tensor:
        return torch.stack([1.5 * torch.tanh(s[:, 0]), 0.7 * torch.tanh(s[:, 1])], 1)

    @staticmethod
    def next_obs(s, a):
        return s

    def rollout_step(self):
        def step(s, a):
            self.evaluations += s.shape[0]
            return s, -((a - self.target(s)) ** 2).sum(1), None
        return step


def settings(method, k, horizon=H, **kw):
    return PlannerSettings(horizon=horizon, num_samples=k, gamma=1.0, action_low=LOW,
                           action_high=HIGH, terminal_value=False, method=method, **kw)


@pytest.fixture(scope="module")
def toy():
    torch.manual_seed(0)
    low, high = torch.tensor(LOW), torch.tensor(HIGH)
    actor = Actor(OBS, ACT, [8], low, high)   # unused by uniform sampling without a value
    return actor, Critic(OBS, ACT, [8]), torch.randn(48, OBS)


def run(method, k, states, actor, critic, seed=0, **kw):
    model = QuadraticModel()
    out = plan(states, settings(method, k, **kw), model, actor, actor, critic,
               torch.Generator().manual_seed(seed))
    return out, model.evaluations


def test_cem_and_mppi_beat_random_shooting_at_equal_model_evaluations(toy):
    actor, critic, s = toy
    target = QuadraticModel.target(s)
    rs, rs_evals = run("random", 256, s, actor, critic)
    gap_rs = float(-rs.best_score.mean())
    err_rs = float((rs.action - target).norm(dim=1).mean())
    for method in ("cem", "mppi"):
        out, evals = run(method, 256, s, actor, critic, iterations=4)
        assert evals == rs_evals == s.shape[0] * 256 * H
        gap = float(-out.best_score.mean())
        err = float((out.action - target).norm(dim=1).mean())
        # random shooting in 8 dimensions stays far from the optimum; refitting gets close
        assert gap < 0.25 * gap_rs, (method, gap, gap_rs)
        assert err < 0.5 * err_rs, (method, err, err_rs)
        assert torch.all(out.best_score <= 1e-6)                   # 0 is the optimum


def test_one_round_is_random_shooting_itself(toy):
    actor, critic, s = toy
    rs, _ = run("random", 64, s, actor, critic, seed=5)
    for method in ("cem", "mppi"):
        one, _ = run(method, 64, s, actor, critic, seed=5, iterations=1)
        assert torch.equal(one.action, rs.action)
        assert torch.equal(one.best_score, rs.best_score)


@pytest.mark.parametrize("k,iterations,rounds", [(256, 4, (64,) * 4), (10, 3, (4, 3, 3)),
                                                 (3, 8, (1, 1, 1)), (7, 1, (7,))])
def test_rounds_spend_exactly_k_evaluations(toy, k, iterations, rounds):
    actor, critic, s = toy
    st = settings("cem", k, iterations=iterations)
    assert st.rounds == rounds and sum(st.rounds) == k
    out, evals = run("cem", k, s[:5], actor, critic, iterations=iterations, keep_samples=True)
    assert evals == 5 * k * H
    assert out.scores.shape == (5, k) and out.sequences.shape == (5, k, H, ACT)
    # the label is the best of every round's sequences
    best = out.scores.argmax(1)
    assert torch.equal(out.action, out.sequences[torch.arange(5), best, 0])
    low, high = torch.tensor(LOW), torch.tensor(HIGH)
    assert torch.all(out.sequences >= low) and torch.all(out.sequences <= high)


def test_later_rounds_draw_around_the_refitted_mean(toy):
    actor, critic, s = toy
    out, _ = run("cem", 64, s[:6], actor, critic, iterations=2, keep_samples=True)
    first, second = out.sequences[:, :32], out.sequences[:, 32:]
    mean, _ = refit(first, out.scores[:, :32], settings("cem", 64, iterations=2),
                    torch.zeros(6, H, ACT), torch.full((6, H, ACT), 10.0))
    assert torch.allclose(second[:, 0], mean)      # the refitted mean is scored as sample 0


def test_refit_elites_and_temperature():
    st = settings("cem", 4, elite_frac=0.5)
    seqs = torch.tensor([0.0, 1.0, 2.0, 3.0]).view(1, 4, 1, 1)
    scores = torch.tensor([[0.0, 3.0, 1.0, 2.0]])               # elites: the 1.0 and 3.0 seqs
    big = torch.full((1, 1, 1), 10.0)
    mean, std = refit(seqs, scores, st, torch.zeros(1, 1, 1), big)
    assert mean.item() == pytest.approx(2.0) and std.item() == pytest.approx(1.0)
    cold = PlannerSettings(1, 4, 1.0, (0.0,), (3.0,), method="mppi", elite_frac=0.5,
                           temperature=1e-3)
    hot = PlannerSettings(1, 4, 1.0, (0.0,), (3.0,), method="mppi", elite_frac=0.5,
                          temperature=1e3)
    assert refit(seqs, scores, cold, torch.zeros(1, 1, 1), big)[0].item() == \
        pytest.approx(1.0, abs=1e-4)                             # the best elite alone
    assert refit(seqs, scores, hot, torch.zeros(1, 1, 1), big)[0].item() == \
        pytest.approx(2.0, abs=1e-2)                             # the plain mean
    # the std is clamped: min_std from below, max_std (winning) from above
    assert refit(seqs, scores, st, torch.full((1, 1, 1), 5.0), big)[1].item() == 5.0
    assert refit(seqs, scores, st, torch.full((1, 1, 1), 5.0), big * 0.03)[1].item() == \
        pytest.approx(0.3)


def test_shift_plan_drops_the_executed_action_and_repeats_the_last():
    mean = torch.arange(8.0).view(1, 4, 2)                      # steps (0,1) (2,3) (4,5) (6,7)
    assert shift_plan(mean, 4).tolist() == [[[2, 3], [4, 5], [6, 7], [6, 7]]]
    assert shift_plan(mean, 2).tolist() == [[[2, 3], [4, 5]]]    # H dropped
    assert shift_plan(mean, 6).tolist() == [[[2, 3], [4, 5], [6, 7], [6, 7], [6, 7], [6, 7]]]
    assert shift_plan(mean[:, :1], 3) is None and shift_plan(mean, 0) is None


def test_warm_start_draws_half_the_first_round_around_the_shifted_plan(toy):
    actor, critic, s = toy
    st = settings("mppi", 64, iterations=2, keep_samples=True, std=0.1, sampling="mixed")
    warm = torch.zeros(3, H, ACT) + torch.tensor([0.5, -0.25])
    model = QuadraticModel()
    out = plan(s[:3], st, model, actor, actor, critic, torch.Generator().manual_seed(0), warm)
    near, cold = out.sequences[:, :16], out.sequences[:, 16:32]
    assert torch.equal(near[:, 0], warm)                         # the plan itself, re-scored
    # the rest of its half within a few std (0.1 x half range: 0.2 and 0.1) of it
    spread = (near - warm.unsqueeze(1)).abs().amax((0, 1, 2))
    assert spread[0] < 0.2 * 5 and spread[1] < 0.1 * 5
    # the other half as a cold round draws it: mu's own model rollout first (mixed sampling),
    # then its perturbations and uniform draws far from the warm plan
    assert torch.allclose(cold[:, 0], policy_sequence(s[:3], H, model, actor)[:, 0])
    assert (cold - warm.unsqueeze(1)).abs().amax() > 1.0
    # with only one sequence in the round, it is the warm plan
    one = plan(s[:3], settings("cem", 2, iterations=2, keep_samples=True), QuadraticModel(),
               actor, actor, critic, torch.Generator().manual_seed(0), warm)
    assert torch.equal(one.sequences[:, 0], warm)
    with pytest.raises(ValueError, match="warm start plan of shape"):
        plan(s[:3], st, QuadraticModel(), actor, actor, critic, None, warm[:, :2])


def _mpc_agent(planner):
    cfg = Config()
    cfg.schedule.algo, cfg.schedule.horizon = "mpc", 3
    cfg.planner.planner, cfg.planner.num_samples, cfg.planner.plan_iterations = planner, 16, 2
    cfg.learn.random_steps = 0
    cfg.model.actor_hidden = cfg.model.critic_hidden = cfg.model.model_hidden = [8]
    return Agent(OBS, ACT, np.array(LOW), np.array(HIGH), cfg, seed=0, device="cpu")


def test_acting_warm_starts_from_the_previous_step_and_resets_per_episode(monkeypatch):
    agent = _mpc_agent("cem")
    seen, real = [], agent.plan

    def spy(states, warm=None):
        out = real(states, warm)
        seen.append((warm, out.mean))
        return out

    monkeypatch.setattr(agent, "plan", spy)
    obs = np.zeros(OBS, np.float32)
    agent.act(obs, explore=False)
    agent.act(obs, explore=False)
    assert seen[0][0] is None
    assert torch.equal(seen[1][0], shift_plan(seen[0][1], 3))
    agent.start_episode()
    agent.act(obs, explore=False)
    assert seen[2][0] is None
    agent.cfg.planner.plan_warm_start = False
    agent.act(obs, explore=False)
    agent.act(obs, explore=False)
    assert seen[4][0] is None
    random_agent = _mpc_agent("random")
    random_agent.act(obs, explore=False)
    assert random_agent._warm is None


def test_same_seed_same_plan_other_seed_other_plan(toy):
    actor, critic, s = toy
    for method in ("cem", "mppi"):
        a, _ = run(method, 64, s, actor, critic, seed=11, keep_samples=True)
        b, _ = run(method, 64, s, actor, critic, seed=11, keep_samples=True)
        c, _ = run(method, 64, s, actor, critic, seed=12, keep_samples=True)
        assert torch.equal(a.sequences, b.sequences) and torch.equal(a.action, b.action)
        assert not torch.equal(a.sequences, c.sequences)


@pytest.mark.parametrize("name,value", [("planner", "icem"), ("planner", 1),
                                        ("plan_iterations", 0), ("plan_iterations", 65),
                                        ("plan_iterations", 2.5), ("plan_elite_frac", 0.0),
                                        ("plan_elite_frac", 1.5), ("plan_temperature", 0.0),
                                        ("plan_std", -1.0), ("plan_min_std", -0.1),
                                        ("plan_warm_start", "yes")])
def test_bad_planner_settings_are_refused_with_one_line(name, value):
    cfg = Config()
    before = cfg.flat()
    with pytest.raises(ConfigError) as exc:
        cfg.set_flat(name, value)
    msg = str(exc.value)
    assert name in msg and "\n" not in msg
    assert cfg.flat() == before


def test_planner_knobs_are_live_and_reach_the_settings():
    specs = spec_by_name()
    names = ("planner", "plan_iterations", "plan_elite_frac", "plan_temperature", "plan_std",
             "plan_min_std", "plan_warm_start")
    assert not any(specs[n].read_only for n in names)
    cfg = Config()
    assert cfg.planner.planner == "random"                      # the paper's planner by default
    for name, value in zip(names, ("mppi", 6, 0.25, 2.0, 0.8, 0.1, False)):
        cfg.set_flat(name, value)
    st = PlannerSettings.from_config(cfg, 3, LOW, HIGH)
    assert (st.method, st.iterations, st.elite_frac, st.temperature, st.std, st.min_std) == \
        ("mppi", 6, 0.25, 2.0, 0.8, 0.1)
    with pytest.raises(ValueError, match="unknown planner"):
        PlannerSettings(3, 8, 0.9, LOW, HIGH, method="icem")
    with pytest.raises(ValueError, match="iterations >= 1"):
        PlannerSettings(3, 8, 0.9, LOW, HIGH, method="cem", iterations=0)


class _CountingEnv:
    """Three-step episodes; records the order of resets and steps."""

    def __init__(self) -> None:
        self.log, self.t = [], 0

    def reset(self, seed=None):
        self.log.append("reset")
        self.t = 0
        return np.zeros(OBS, np.float32), {}

    def step(self, action):
        self.log.append("step")
        self.t += 1
        return np.zeros(OBS, np.float32), 0.0, False, self.t >= 3, {}


def test_evaluation_episodes_reset_the_warm_start_before_their_first_step():
    from gtmbmf_ros.core.trainer import episode_returns
    env, agent = _CountingEnv(), _mpc_agent("mppi")
    starts = []

    def on_reset():
        starts.append(env.log[-1])
        agent.start_episode()
        assert agent._warm is None

    def policy(o):
        return agent.act(o, explore=False)

    episode_returns(policy, env, 3, 0, on_reset)
    assert starts == ["reset"] * 3 and env.log.count("step") == 9


def test_the_trainer_runs_mpc_with_cem_warm_started(tmp_path):
    from gtmbmf_ros.core.trainer import Trainer
    cfg = Config()
    over = {"algo": "mpc", "planner": "cem", "plan_iterations": 2, "num_samples": 8,
            "horizon": 2, "total_steps": 60, "random_steps": 20, "learning_starts": 20,
            "batch_size": 16, "actor_hidden": [16], "critic_hidden": [16],
            "model_hidden": [16], "eval_every": 0, "checkpoint_every": 0}
    for name, value in over.items():
        cfg.set_flat(name, value)
    trainer = Trainer(cfg, tmp_path, quiet=True)
    resets, start = [], trainer.agent.start_episode
    trainer.agent.start_episode = lambda: (resets.append(trainer.agent.env_steps), start())
    warm_calls, plan_ = [], trainer.agent.plan
    trainer.agent.plan = lambda s, warm=None: (warm_calls.append(warm is not None),
                                               plan_(s, warm))[1]
    trainer.train()
    assert trainer.agent.env_steps == 60 and resets[:1] == [0]
    assert len(warm_calls) >= 40 and not warm_calls[0] and all(warm_calls[-10:])
    assert trainer.agent._warm is None          # the run's last episode ended
