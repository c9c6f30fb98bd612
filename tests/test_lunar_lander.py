"""LunarLanderContinuous-v3 (the paper's fifth task, Box2D): the env through our factory, and a
tiny in-process run of config/lunar_lander.yaml whose replay buffer books the lander's crash
and landing as terminations (no bootstrap) and the budget's cut as a truncation."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.results import THRESHOLDS, read_csv
from gtmbmf_ros.core.spec import ConfigError
from gtmbmf_ros.core.trainer import Trainer
from gtmbmf_ros.envs import LUNAR_LANDER_ID, joint_state, make_env, step_seconds

pytest.importorskip("Box2D", reason="the box2d extra is not installed (make venv installs it)")

CONFIG = Path(__file__).resolve().parents[1] / "config" / "lunar_lander.yaml"
# LunarLander's reward on its terminal step is exactly -100 (crash, or off the screen) or
# +100 (at rest); no other step gets a reward of that size
TERMINAL_REWARD = 100.0
# every stage on a small budget: 100 random steps, stage 2 (H 1) for the episode after the
# first one to end past 100 steps, then H 0; small nets and few updates, so it takes seconds
TINY = {"total_steps": 500, "random_steps": 100, "learning_starts": 64, "batch_size": 32,
        "pretrain_steps": 100, "reduce_every_steps": 1, "horizon": 1,
        "actor_hidden": [32, 32], "critic_hidden": [32, 32], "model_hidden": [32],
        "num_samples": 16, "plan_batch": 8, "eval_every": 0, "checkpoint_every": 1,
        "seed": 2}


def _run(env, policy, limit=1000):
    obs, _ = env.reset(seed=0)
    for t in range(1, limit + 1):
        obs, r, term, trunc, info = env.step(policy(obs))
        if term or trunc:
            return t, r, term, trunc, info
    raise AssertionError(f"no episode end in {limit} steps")


def test_config_names_the_task():
    cfg = load_config(CONFIG)
    assert cfg.trainer.env_id == LUNAR_LANDER_ID
    assert THRESHOLDS[LUNAR_LANDER_ID] == 200.0
    assert cfg.model.termination_head        # the crash / landing ends the planner's rollout


def test_factory_spaces_joints_and_step_time():
    env = make_env(LUNAR_LANDER_ID, seed=0)
    assert env.observation_space.shape == (8,) and env.action_space.shape == (2,)
    np.testing.assert_array_equal(env.action_space.low, [-1, -1])
    assert step_seconds(env) == pytest.approx(1 / 50)      # Box2D world step, FPS 50
    names, pos, vel = joint_state(env)
    assert names == ["joint0", "joint1"]                     # the two legs
    assert pos.shape == vel.shape == (2,) and np.all(np.isfinite(pos))
    legs = env.unwrapped.legs
    np.testing.assert_allclose(pos, [legs[0].joint.angle, legs[1].joint.angle])
    env.close()


def test_crash_and_landing_are_terminations_the_time_limit_a_truncation():
    from gymnasium.envs.box2d.lunar_lander import heuristic

    env = make_env(LUNAR_LANDER_ID, seed=0)
    # engines off: it falls onto the moon
    t, r, term, trunc, info = _run(env, lambda o: np.array([-1.0, 0.0], np.float32))
    assert (term, trunc, r) == (True, False, -TERMINAL_REWARD) and t < 200, (t, r)
    assert "physics_error" not in info
    # gymnasium's hand-written controller lands it and it comes to rest
    t, r, term, trunc, _ = _run(env, lambda o: heuristic(env.unwrapped, o).astype(np.float32))
    assert (term, trunc, r) == (True, False, TERMINAL_REWARD), (t, r)
    env.close()
    env = make_env(LUNAR_LANDER_ID, seed=0, max_episode_steps=5)
    t, r, term, trunc, _ = _run(env, lambda o: np.zeros(2, np.float32))
    assert (t, term, trunc) == (5, False, True)
    env.close()


@pytest.mark.parametrize("env_id, reason", [
    ("LunarLanderContinuous-v2", "deprecated"),
    ("LunarLandr-v3", "doesn't exist"),
])
def test_an_env_id_gymnasium_cannot_make_is_one_line(env_id, reason):
    with pytest.raises(ConfigError) as err:
        make_env(env_id)
    text = str(err.value)
    assert text.startswith(f"env_id {env_id}: ") and reason in text and "\n" not in text


def test_trainer_refuses_an_env_id_it_cannot_make_with_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "gtmbmf_ros.core.trainer", "--config", str(CONFIG),
                        "--set", "env_id=LunarLandr-v3", "--out", str(tmp_path / "run")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        "trainer: refusing to start: env_id LunarLandr-v3: Environment `LunarLandr` doesn't "
        "exist."), r.stderr
    assert not (tmp_path / "run" / "episodes.csv").exists()


def test_trainer_runs_lunar_lander_and_books_terminations(tmp_path):
    cfg = load_config(CONFIG, TINY)
    progress = Trainer(cfg, tmp_path, quiet=True).train()
    assert progress.env_steps == TINY["total_steps"] and not progress.stopped

    rows = read_csv(tmp_path / "episodes.csv")
    assert {r["stage"] for r in rows} == {"1", "2", "3"}, rows
    lengths = [int(r["length"]) for r in rows]
    assert sum(lengths) == TINY["total_steps"]

    buf = load_checkpoint(tmp_path / "checkpoint.pt")["agent"]["buffer"]["data"]
    reward = buf["reward"].numpy()
    term, trunc = buf["terminated"].numpy(), buf["truncated"].numpy()
    assert reward.shape == (TINY["total_steps"],)
    ends = np.cumsum(lengths) - 1                     # buffer row of each episode's last step
    # every episode but the last one ended by crashing or landing (a random or barely
    # trained lander does not hover for 1,000 steps), the last one was cut by the budget
    assert np.all(term[ends[:-1]] == 1) and np.all(trunc[ends[:-1]] == 0)
    assert trunc[ends[-1]] == 1
    assert trunc.sum() == 1
    # terminated exactly where the env gave its terminal reward, nowhere else
    np.testing.assert_array_equal(term == 1, np.abs(reward) == TERMINAL_REWARD)
    assert term.sum() >= 3, "too few crashes for the test to mean anything"
