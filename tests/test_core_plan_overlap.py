"""plan_overlap (core/background_planner.py OverlappedPlanner): the imitation stage's planner
calls run on a thread, one call late. The labels fitted at a call are the worker's plan of the
previous call's states on the networks at its hand-over; only a stage's first call plans in
place; the run does not depend on thread timing; a trainer run leaves no thread; plan_async
and plan_overlap together are refused in one line."""
from __future__ import annotations

import copy
import time

import pytest
import torch

from gtmbmf_ros.core import background_planner
from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.planner import PlannerSettings, plan
from gtmbmf_ros.core.session import Session, SessionError
from gtmbmf_ros.core.trainer import Trainer

from test_core_background_planner import imitating_agent, planner_threads
from test_core_session import SMALL, SPACES, Lines, Stream, feed
from test_resume import ROOT, TINY, table

OVERLAP = {"plan_overlap": True, "updates_per_step": 2, "plan_every": 1}


def test_each_call_fits_the_labels_the_worker_planned_for_the_call_before():
    agent = imitating_agent(**OVERLAP)
    in_place, handed, fitted = [], [], []
    real_plan = agent.plan
    agent.plan = lambda states: in_place.append(states) or real_plan(states)
    real_hand = background_planner._Worker.hand

    def hand(worker, states):       # the networks and settings the worker will plan with
        nets = {n: copy.deepcopy(getattr(agent, n)) for n in ("model", "actor", "actor_t",
                                                                "critic_t")}
        handed.append((states, nets, agent.schedule.horizon))
        real_hand(worker, states)

    real_batch = type(agent)._imitation_batch
    try:
        background_planner._Worker.hand = hand
        type(agent)._imitation_batch = lambda self, b: fitted.append(real_batch(self, b)) \
            or fitted[-1]
        for _ in range(3):
            agent.update()
    finally:
        background_planner._Worker.hand = real_hand
        type(agent)._imitation_batch = real_batch
    worker = agent.overlap.worker
    try:
        assert len(in_place) == 1, "only the stage's first call plans in place"
        assert len(fitted) == len(handed) == 6       # 3 env steps x UTD 2, one call each
        assert torch.equal(fitted[0][0], handed[0][0])
        gen = torch.Generator().manual_seed(agent.seed + 2)
        for i in range(1, 6):
            states, nets, h = handed[i - 1]
            want = plan(states, PlannerSettings.from_config(agent.cfg, h, agent.low,
                                                            agent.high),
                        nets["model"], nets["actor"], nets["actor_t"], nets["critic_t"], gen)
            assert torch.equal(fitted[i][0], states)
            assert torch.equal(fitted[i][1], want.action), f"call {i}"
        assert worker.calls >= 5
    finally:
        agent.close()
    assert not planner_threads()


def run_updates(slow: bool, n: int = 6) -> dict[str, torch.Tensor]:
    agent = imitating_agent(**OVERLAP)
    if slow:        # the worker takes far longer than an update: the training thread waits
        real = background_planner.plan
        background_planner.plan = lambda *a, **k: time.sleep(0.05) or real(*a, **k)
    try:
        for _ in range(n):
            agent.update()
    finally:
        if slow:
            background_planner.plan = real
        agent.close()
    return {k: v.clone() for k, v in agent.actor.state_dict().items()}


def test_the_run_does_not_depend_on_how_fast_the_worker_is():
    fast, slow = run_updates(False), run_updates(True)
    assert all(torch.equal(fast[k], slow[k]) for k in fast)
    # and the thread's labels are not the in-place planner's: the knob does something
    agent = imitating_agent(**{**OVERLAP, "plan_overlap": False})
    for _ in range(6):
        agent.update()
    assert not all(torch.equal(fast[k], v) for k, v in agent.actor.state_dict().items())


def test_a_trainer_run_is_reproducible_and_leaves_no_thread(tmp_path):
    over = {**TINY, "horizon": 2, "updates_per_step": 2, "plan_overlap": True,
            "total_steps": 600}
    for name in ("a", "b"):
        cfg = load_config(ROOT / "config/pendulum.yaml", over)
        Trainer(cfg, tmp_path / name, quiet=True).train()
        assert not planner_threads(), "the trainer closed its session"
    for name in ("episodes.csv", "evals.csv"):
        assert table(tmp_path / "a" / name) == table(tmp_path / "b" / name), name


def test_plan_async_with_plan_overlap_is_refused_in_one_line(tmp_path):
    cfg = load_config("config/pendulum.yaml", {**SMALL, "plan_overlap": True})
    with pytest.raises(SessionError, match="set one of them") as err:
        Session(cfg, SPACES, [""], out_dir=tmp_path / "run", log=Lines(), lockstep=False,
                plan_async=True)
    assert "\n" not in str(err.value)
    assert not planner_threads()


def test_a_lockstep_session_imitates_on_the_threads_calls_and_counts_them(tmp_path):
    cfg = load_config("config/pendulum.yaml", {**SMALL, "learning_starts": 20, "horizon": 3,
                                               **OVERLAP})
    s = Session(cfg, SPACES, [""], out_dir=tmp_path, log=Lines())
    st = Stream()
    try:
        feed(s, "", st.rows(30) + st.rows(30))      # stage 1, then 30 imitation steps
        assert s.agent.schedule.stage == 2
        status = s.status()
        # 30 env steps x UTD 2 calls, each handed to the thread (the first also planned in
        # place); the last may still be in flight
        assert status["overlap_plans"] in (59, 60), status
        assert "imitation_loss" in s.agent.last_losses
        assert len(planner_threads()) == 1
    finally:
        s.close()
    assert not planner_threads()
