"""A real-time sim (``lockstep: false``) and its learner over real rclpy: the robot does not
move before the learner listens (``wait_for_learner``, the default), so the learner gets every
training transition from seq 0 and the run ends on its budget, whichever node starts first;
and a learner that stops or dies mid-run never leaves the sim waiting forever: the sim holds
while no learner listens, follows the count of the learner that comes back, and the run still
ends with exactly ``total_steps`` training steps booked."""
from __future__ import annotations

import signal
import time

import numpy as np
import pytest

import graph
from probe import Probe
from reliability import DIMS, buffer_matrix, latest, row_matrix, sigkill

from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.results import read_csv

pytestmark = pytest.mark.ros
EP_LEN = 200
RT = {"lockstep": False, "control_rate": 100.0, "eval_every": 0, "decoupled": True,
      "checkpoint_every": 1, "updates_per_step": 1, "num_samples": 8, "status_period": 0.25}


def _train(probe):
    return [t for t in probe.messages("transition") if not t["eval"]]


@pytest.fixture
def watcher(ros_env):
    """Subscribed before any node starts: it sees every transition the sim publishes. Not
    named ``recorder`` and publishing no learner_progress, so the sim does not wait for it."""
    p = Probe(ros_env.domain_id, name="watcher")
    p.listen("transition", DIMS)
    p.listen("sim_status", status=True)
    p.listen("learner_status", status=True)
    yield p
    p.close()


def test_realtime_sim_started_first_waits_for_the_learner(ros_env, watcher, tmp_path):
    total = 2 * EP_LEN
    args = graph.ros_args({**graph.FAST, **RT, "total_steps": total, "out_dir": str(tmp_path)})
    sim = ros_env.spawn_node("gtmbmf_ros.nodes.sim", args)
    policy = ros_env.spawn_node("gtmbmf_ros.nodes.policy", args)
    ros_env.wait_output(sim, "waiting for the learner before the first step", 120)
    watcher.wait_for(lambda: len(watcher.messages("sim_status")) >= 3, 60, "sim_status")
    time.sleep(3.0)                 # a robot left alone would have taken 300 steps by now
    s = watcher.messages("sim_status")[-1]
    assert (s["sim_steps"], s["sent_train"], s["waiting"]) == ("0", "0", "1"), s
    assert watcher.messages("transition") == []
    learner = ros_env.spawn_node("gtmbmf_ros.nodes.learner", args)
    assert learner.wait(300) == 0, ros_env.all_output()
    sent = watcher.wait_for(lambda: (lambda t: t if len(t) >= total else None)(
        _train(watcher)), 60, "the watcher to hold the run", seen=lambda: len(_train(watcher)))
    assert [t["seq"] for t in sent] == list(range(total)), "the robot ran before the learner"
    ck = load_checkpoint(tmp_path / "checkpoint.pt")
    assert np.array_equal(buffer_matrix(ck), row_matrix(sent)), "not every row, in order"
    assert ck["session"]["sources"]["."]["train_steps"] == total
    assert [int(r["length"]) for r in read_csv(tmp_path / "episodes.csv")] == [EP_LEN] * 2
    assert all(s["lost"] == "0" for s in watcher.messages("learner_status"))
    assert "learner subscribed: starting" in ros_env.output(sim)
    assert sim.poll() is None and policy.poll() is None      # nodes; the learner ends the run


def _mid_episode(probe, min_episode: int) -> dict:
    """The newest transition seen, once it is in the middle of an episode (>= 50 steps, half
    a second at 100 Hz, before the episode ends and is checkpointed)."""
    def newest():
        train = _train(probe)
        t = train[-1] if train else None
        return t if t and t["episode"] >= min_episode and 50 <= t["step"] <= 150 else None
    return probe.wait_for(newest, 180, f"training episode >= {min_episode} under way")


def test_realtime_learner_stops_and_dies_mid_run(ros_env, watcher, tmp_path):
    """SIGINT: the learner leaves the graph (final checkpoint), the sim holds the robot and
    goes on once the restarted learner listens. SIGKILL: the graph still lists the dead
    learner for a while, the sim steps on into the void; the restarted learner counts fewer
    than were sent and the sim follows it (the lost episode is run again)."""
    total = 6 * EP_LEN
    over = {**graph.FAST, **RT, "total_steps": total, "out_dir": str(tmp_path)}
    args = graph.ros_args(over)
    resume = graph.ros_args({**over, "resume": True})
    learner = ros_env.spawn_node("gtmbmf_ros.nodes.learner", args)
    policy = ros_env.spawn_node("gtmbmf_ros.nodes.policy", args)
    sim = ros_env.spawn_node("gtmbmf_ros.nodes.sim", args)

    # -- a clean stop: the robot is held while no learner listens ---------------------------
    _mid_episode(watcher, 1)
    learner.send_signal(signal.SIGINT)
    assert learner.wait(120) == 0, ros_env.all_output()
    held = latest(watcher, "sim_status", lambda s: s["learner_holds"] == "1"
                  and s["waiting"] == "1", 60, "the sim holding the robot")
    time.sleep(2.0)
    now = watcher.messages("sim_status")[-1]
    assert now["sim_steps"] == held["sim_steps"] and now["waiting"] == "1", (held, now)
    assert "learner gone" in ros_env.output(sim)
    learner = ros_env.spawn_node("gtmbmf_ros.nodes.learner", resume)
    latest(watcher, "sim_status", lambda s: int(s["sim_steps"]) > int(held["sim_steps"]), 180,
           "the robot going on with the restarted learner")

    # -- a SIGKILL: the count goes back, the sim follows it -----------------------------------
    ep = _mid_episode(watcher, max(t["episode"] for t in _train(watcher)) + 1)
    sigkill(learner)
    ck = load_checkpoint(tmp_path / "checkpoint.pt")["session"]["sources"]["."]
    # whole episodes only, none the robot had not finished (it steps on after the kill, so
    # the newest episode seen since is an upper bound)
    assert ck["train_steps"] == ck["train_episodes"] * EP_LEN, ck
    assert ck["train_episodes"] <= max(t["episode"] for t in _train(watcher)), (ck, ep)
    learner = ros_env.spawn_node("gtmbmf_ros.nodes.learner", resume)
    latest(watcher, "sim_status", lambda s: int(s["learner_restarts"]) >= 1, 180,
           "the sim following the restarted learner's count")

    # -- the run ends by itself, on budget -----------------------------------------------------
    assert learner.wait(400) == 0, ros_env.all_output()
    done = load_checkpoint(tmp_path / "checkpoint.pt")
    assert done["session"]["sources"]["."]["train_steps"] == total
    rows = read_csv(tmp_path / "episodes.csv")
    assert sum(int(r["length"]) for r in rows) == total
    assert [int(r["episode"]) for r in rows] == list(range(len(rows)))
    out = ros_env.output(sim)
    assert "learner went back" in out or "came back with" in out, out[-4000:]
    # the sim's run ends there too (it does not hold, waiting for a learner that is done)
    ros_env.wait_output(sim, "run complete", 60)
    assert sim.poll() is None and policy.poll() is None
    print(f"\nreal-time learner stop + kill: {len(rows)} episodes booked "
          f"({sorted(int(r['length']) for r in rows)}), sim sent "
          f"{len(_train(watcher))} training transitions for a budget of {total}")


def test_plan_async_learner_imitates_on_its_planner_thread_and_exits(ros_env, watcher, tmp_path):
    """``plan_async: true``: the learner's labels come from its planner thread through the
    imitation stage (``async_plans`` in learner_status), the run ends on budget with every
    transition booked and the node exits 0 (the thread stopped); without ``decoupled`` the
    same parameter is refused at start with one line."""
    total = 4 * EP_LEN                       # stage 1, H 2, H 1, stage 3
    over = {**graph.FAST, **RT, "total_steps": total, "out_dir": str(tmp_path / "run")}
    refused = ros_env.spawn_node("gtmbmf_ros.nodes.learner", graph.ros_args(
        {**over, "decoupled": False, "plan_async": True, "out_dir": str(tmp_path / "no")}))
    assert refused.wait(120) == 2, ros_env.output(refused)
    err = ros_env.output(refused)
    assert "plan_async needs a decoupled learner" in err and "Traceback" not in err, err
    assert not (tmp_path / "no" / "checkpoint.pt").exists()
    args = graph.ros_args({**over, "plan_async": True})
    learner = ros_env.spawn_node("gtmbmf_ros.nodes.learner", args)
    policy = ros_env.spawn_node("gtmbmf_ros.nodes.policy", args)
    sim = ros_env.spawn_node("gtmbmf_ros.nodes.sim", args)
    assert learner.wait(300) == 0, ros_env.all_output()
    plans = [int(s["async_plans"]) for s in watcher.messages("learner_status")
             if "async_plans" in s and s["stage"] == "2"]
    assert plans and max(plans) > 0, plans
    done = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    assert done["session"]["sources"]["."]["train_steps"] == total
    assert done["agent"]["schedule"]["stage"] == 3
    assert sim.poll() is None and policy.poll() is None
