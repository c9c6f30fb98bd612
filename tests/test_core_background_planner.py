"""plan_async (core/background_planner.py): imitation labels from a planner thread for a
decoupled learner. The worker plans exactly what the planner would on the networks as they
were at the hand-over; the training thread then stops calling the planner; labels from
before the end of imitation are dropped; lockstep refuses it; close leaves no thread."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import torch

from gtmbmf_ros.core.agent import Agent
from gtmbmf_ros.core.background_planner import BackgroundPlanner
from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.planner import PlannerSettings, plan
from gtmbmf_ros.core.session import Session, SessionError

from test_core_session import SMALL, SPACES, Lines, Stream, feed

LOW, HIGH = np.array([-2.0], np.float32), np.array([2.0], np.float32)


def planner_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "planner" and t.is_alive()]


def imitating_agent(**over) -> Agent:
    cfg = load_config("config/pendulum.yaml", {**SMALL, "learning_starts": 20,
                                               "plan_precision": "exact", **over})
    agent = Agent(3, 1, LOW, HIGH, cfg, seed=3)
    rng = np.random.default_rng(0)
    for _ in range(64):
        obs = rng.normal(size=3).astype(np.float32)
        agent.observe(obs, rng.uniform(-2, 2, 1).astype(np.float32), float(-obs @ obs),
                      obs * 0.9, False, False)
    agent.schedule.set(stage=2, horizon=2)
    return agent


def wait_for(cond, timeout=20.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.01)


def test_the_worker_plans_what_the_planner_would_on_the_handed_over_networks():
    agent = imitating_agent()
    bg = BackgroundPlanner(agent, seed=11)
    try:
        wait_for(bg.worker.idle.is_set)
        before = {k: v.clone() for k, v in agent.actor.state_dict().items()}
        bg.exchange()                               # the job: the networks as they are now
        agent.update()          # the optimisers step while the worker plans on its copies
        assert not all(torch.equal(before[k], v) for k, v in agent.actor.state_dict().items())
        wait_for(lambda: not bg.worker.done.empty())
        states, labels = bg.worker.done.queue[0]
        bg.exchange()
        assert bg.plans == 1 and agent._label_memory[-1][1] is labels
    finally:
        bg.close()
    # the same call on a fresh agent of the same seed and data, at hand-over time
    ref = imitating_agent()
    settings = PlannerSettings.from_config(ref.cfg, 2, ref.low, ref.high)
    want = plan(states, settings, ref.model, ref.actor, ref.actor_t, ref.critic_t,
                torch.Generator().manual_seed(11))
    assert labels.shape == (SMALL["plan_batch"], 1)
    assert torch.equal(labels, want.action)


def test_a_decoupled_session_imitates_on_the_threads_labels_not_the_planner(tmp_path,
                                                                              monkeypatch):
    cfg = load_config("config/pendulum.yaml", {**SMALL, "learning_starts": 20,
                                               "horizon": 3, "label_memory": 2})
    s = Session(cfg, SPACES, [""], out_dir=tmp_path, log=Lines(), lockstep=False,
                plan_async=True)
    a = s.agent
    calls = []
    real_plan = a.plan
    monkeypatch.setattr(a, "plan", lambda states, *w: calls.append(1) or real_plan(states, *w))
    st = Stream()
    try:
        feed(s, "", st.rows(30) + st.rows(30))
        assert a.schedule.stage == 2 and s.owed == 60
        for _ in range(60):
            s.train_step()
            time.sleep(0.002)           # the worker's turn (in a learner: the other core)
        status = s.status()
        assert status["async_plans"] >= 2, status
        assert "imitation_loss" in a.last_losses
        # the training thread planned once, for the stage's first step, then never again
        assert len(calls) == 1
        assert len(a._label_memory) == 2                # label_memory still bounds the fit
        assert len(planner_threads()) == 1
    finally:
        s.close()
    assert not planner_threads()


def test_labels_planned_before_imitation_ended_are_dropped():
    agent = imitating_agent()
    bg = BackgroundPlanner(agent, seed=0)
    try:
        wait_for(bg.worker.idle.is_set)
        bg.exchange()
        wait_for(lambda: not bg.worker.done.empty())
        agent.schedule.set(horizon=0)            # imitation ends
        bg.exchange()
        assert bg.plans == 0 and not agent._label_memory
        assert bg.worker._jobs.empty(), "no job is handed over outside imitation"
    finally:
        bg.close()
    assert not bg.alive


def test_a_failing_worker_is_reported_by_the_training_thread(monkeypatch):
    agent = imitating_agent()
    bg = BackgroundPlanner(agent, seed=0)
    try:
        monkeypatch.setattr("gtmbmf_ros.core.background_planner.plan",
                            lambda *a, **k: 1 / 0)
        wait_for(bg.worker.idle.is_set)
        bg.exchange()
        wait_for(lambda: not bg.alive)
        with pytest.raises(RuntimeError, match="background planner failed: ZeroDivisionError"):
            bg.exchange()
    finally:
        bg.close()


def test_plan_async_is_refused_for_lockstep_training_in_one_line(tmp_path):
    cfg = load_config("config/pendulum.yaml", SMALL)
    with pytest.raises(SessionError, match="plan_async needs a decoupled learner") as err:
        Session(cfg, SPACES, [""], out_dir=tmp_path / "run", log=Lines(), plan_async=True)
    assert "\n" not in str(err.value)
    assert not planner_threads()
