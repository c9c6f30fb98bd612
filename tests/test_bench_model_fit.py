"""bench/model_fit.py judges the model the first imitation episode plans with: the agent must
stop where stage 2 begins, and the held-out verdict must see a model fit better."""
import sys
from pathlib import Path

import torch

from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.model_learning import model_step
from gtmbmf_ros.core.schedule import IMITATION

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from model_fit import after_stage1, held_out, judge  # noqa: E402

SMALL = {"actor_hidden": [16], "critic_hidden": [16], "model_hidden": [32], "batch_size": 32,
         "pretrain_episodes": 1, "random_steps": 100, "learning_starts": 50,
         "updates_per_step": 1}


def test_stops_where_imitation_begins_with_the_configured_model_updates():
    for m_updates in (1, 3):
        cfg = load_config(None, {**SMALL, "model_updates_per_step": m_updates})
        agent = after_stage1(cfg, seed=0)
        assert agent.schedule.stage == IMITATION
        assert agent.env_steps == 200          # one pendulum episode of stage 1
        # the model's optimiser took one step per model update: (200 - 50 + 1) env steps
        steps = {int(s["step"]) for s in agent.opt_model.state_dict()["state"].values()}
        assert steps == {151 * m_updates}


def test_a_model_fit_longer_on_the_same_data_is_judged_better():
    cfg = load_config(None, SMALL)
    agent = after_stage1(cfg, seed=1)
    episodes = held_out(cfg)
    assert len(episodes) == 4 and episodes[0]["obs"].shape == (200, 3)
    before = judge(agent, episodes, horizon=5)
    torch.manual_seed(0)
    for _ in range(600):
        model_step(agent.model, agent.opt_model, agent.buffer.sample(64, agent.rng))
    after = judge(agent, episodes, horizon=5)
    assert after["dyn"] < 0.5 * before["dyn"], (before, after)
    assert after["obs@5"] < before["obs@5"], (before, after)
