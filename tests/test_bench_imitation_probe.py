"""bench/imitation_probe.py judges labels with the pendulum's closed-form dynamics: they must be
the env's, or its verdicts say nothing about the task that was trained."""
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from gtmbmf_ros.envs import make_env

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from imitation_probe import observe, true_step  # noqa: E402


def test_closed_form_dynamics_are_the_envs():
    env = make_env("gtmbmf/MujocoPendulum-v0", seed=0).unwrapped
    rng = np.random.default_rng(3)
    for _ in range(50):
        th, thd = rng.uniform(-np.pi, np.pi), rng.uniform(-8, 8)
        u = rng.uniform(-3, 3)      # beyond the box: both clip
        env.set_state(th, thd)
        obs, reward, *_ = env.step(np.array([u], dtype=np.float32))
        t_th, t_thd, t_r = true_step(torch.tensor([th]), torch.tensor([thd]),
                                     torch.tensor([u], dtype=torch.float32))
        np.testing.assert_allclose(observe(t_th, t_thd)[0].numpy(), obs, atol=1e-5)
        assert abs(float(t_r[0]) - reward) < 1e-4


def test_the_probes_labels_are_the_agents_own(tmp_path):
    """The probe judges the labels the agent would imitate: its planner call must be
    Agent.plan's (settings and terminal value: SAC's soft V of its Gaussian actor, at the fast
    precision too), for both learners."""
    from gtmbmf_ros.core.agent import Agent
    from gtmbmf_ros.core.config import load_config
    from gtmbmf_ros.core.trainer import env_spaces
    from gtmbmf_ros.core.schedule import IMITATION
    from imitation_probe import planner_labels

    for learner in ("ddpg", "sac"):
        for precision in ("exact", "fast"):
            cfg = load_config(None, {"learner": learner, "plan_precision": precision,
                                     "num_samples": 16, "actor_hidden": [8],
                                     "critic_hidden": [8], "model_hidden": [8]})
            env = make_env(cfg.trainer.env_id, seed=0)
            agent = Agent(*env_spaces(env), cfg, seed=0, device="cpu")
            states = torch.randn(6, 3)
            for horizon in (3, 1):
                agent.schedule.apply(stage=IMITATION, horizon=horizon)
                agent.gen = torch.Generator().manual_seed(5)
                with torch.no_grad():
                    want = agent.plan(states).action
                    got = planner_labels(agent, states, horizon, 5)
                torch.testing.assert_close(got, want, msg=f"{learner} {precision} H {horizon}")


def test_starts_mode_replays_the_runs_own_eval_episodes(tmp_path):
    """``starts`` must show the episodes behind the run's eval mean, one per start: same
    resets, same deterministic actor, same returns as the trainer's last evaluation."""
    from gtmbmf_ros.core.config import load_config
    from gtmbmf_ros.core.episodes import EVAL_SEED_OFFSET
    from gtmbmf_ros.core.results import read_csv
    from gtmbmf_ros.core.trainer import Trainer
    from imitation_probe import eval_starts, load_agent

    seed = 3
    over = {"total_steps": 400, "eval_every": 2, "eval_episodes": 3, "random_steps": 100,
            "learning_starts": 64, "pretrain_episodes": 1, "horizon": 2, "num_samples": 8,
            "updates_per_step": 1, "seed": seed}
    Trainer(load_config("config/pendulum.yaml", over), tmp_path, quiet=True).train()
    last = read_csv(tmp_path / "evals.csv")[-1]
    rows = eval_starts(load_agent(str(tmp_path / "checkpoint.pt")), 3)
    assert [r.reset_seed for r in rows] == [seed + EVAL_SEED_OFFSET + i for i in range(3)]
    assert np.mean([r.ret for r in rows]) == pytest.approx(float(last["eval_return"]), abs=1e-6)
    env = make_env("gtmbmf/MujocoPendulum-v0", seed=0)
    for r in rows:
        obs, _ = env.reset(seed=r.reset_seed)
        assert r.theta0 == pytest.approx(float(np.arctan2(obs[1], obs[0])))
        assert 0.0 <= r.end_angle <= np.pi


def test_net_turns_counts_rotations_through_the_wrap():
    from imitation_probe import net_turns

    def wrap(a):
        return float(np.angle(np.exp(1j * a)))

    round_twice = [wrap(a) for a in np.linspace(0.3, 0.3 + 4 * np.pi, 200)]
    assert net_turns(round_twice) == pytest.approx(2.0)
    assert net_turns(round_twice[::-1]) == pytest.approx(-2.0)
    swing = [wrap(3.0 * np.sin(t)) for t in np.linspace(0, 6 * np.pi, 300)]   # through the bottom and back
    assert net_turns(swing) == pytest.approx(0.0, abs=1e-9)
