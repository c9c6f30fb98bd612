"""bench/imitation_probe.py judges labels with the pendulum's closed-form dynamics: they must be
the env's, or its verdicts say nothing about the task that was trained."""
import sys
from pathlib import Path

import numpy as np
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
