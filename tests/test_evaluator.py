"""Off-robot evaluator: the ROS-free core (core.evaluator) and the node on a real graph."""
from __future__ import annotations

import math
import os
import signal
import time

import numpy as np
import pytest

from gtmbmf_ros.core.agent import Agent
from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.episodes import EVAL_SEED_OFFSET
from gtmbmf_ros.core.evaluator import (CSV_NAME, FIELDS, EvaluationRun, OfflineEvaluator,
                                       Snapshot, SnapshotTrigger)
from gtmbmf_ros.core.policy import actor_meta
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.core.run_dir import SessionError
from gtmbmf_ros.core.trainer import env_spaces, evaluate
from gtmbmf_ros.envs import make_env

ENV = "gtmbmf/MujocoPendulum-v0"
SMALL = {"actor_hidden": [32, 32], "critic_hidden": [32, 32], "model_hidden": [32]}


def agent(seed: int) -> Agent:
    cfg = load_config(None, SMALL)
    return Agent(*env_spaces(make_env(ENV)), cfg, seed=seed)


def weights(a: Agent) -> tuple[dict, dict]:
    """What the learner puts on the wire: meta + float64 arrays."""
    return actor_meta(a), {k: v.numpy().astype(np.float64) for k, v in a.actor_state().items()}


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


# ----------------------------------------------------------------------------- evaluation
def test_scores_a_known_actor_as_the_trainer_does_and_deterministically():
    a = agent(3)
    meta, state = weights(a)
    seed, n = 7, 3
    ref = evaluate(lambda o: a.act(o, explore=False),
                   make_env(ENV, seed=seed + EVAL_SEED_OFFSET), n, seed + EVAL_SEED_OFFSET)
    ev = OfflineEvaluator(ENV, seed, n)
    first = ev.returns(1, meta, state)
    assert (float(np.mean(first)), float(np.std(first))) == ref      # bit for bit
    assert ev.returns(1, meta, state) == first                         # same env, again
    assert OfflineEvaluator(ENV, seed, n).returns(1, meta, state) == first
    other_seed = OfflineEvaluator(ENV, seed + 1, n).returns(1, meta, state)
    assert other_seed != first                        # the reset seeds are the protocol's
    other_actor = ev.returns(2, *weights(agent(4)))
    assert other_actor != first


def test_weights_that_do_not_fit_are_refused_and_counted(tmp_path):
    meta, state = weights(agent(0))
    run = EvaluationRun(OfflineEvaluator(ENV, 0, 1), SnapshotTrigger(every_versions=1),
                        tmp_path)
    bad_shape = {**state, "net.0.weight": np.zeros((5, 3))}
    bad_obs = {**meta, "obs_dim": 4}
    foreign = {"w": np.zeros(3)}
    for i, (m, s) in enumerate(((meta, bad_shape), (bad_obs, state), (meta, foreign)), 1):
        assert run.weights(i, m, s)
        with pytest.raises(ValueError, match=f"weights version {i} do not fit"):
            run.evaluate_next()
    assert run.status()["rejected"] == 3 and run.status()["evaluations"] == 0
    assert read_csv(tmp_path / CSV_NAME) == []
    assert run.weights(4, meta, state) and run.evaluate_next().index == 0   # still works


# ----------------------------------------------------------------------------- snapshots
def snap(version: int, robot: int = 0, t: float = 0.0) -> Snapshot:
    return Snapshot(version, {}, {}, robot_steps=robot, wall_s=t)


def taken(trigger: SnapshotTrigger, arrivals) -> list[int]:
    out = []
    for s in arrivals:
        if trigger.due(s, s.wall_s):
            trigger.taken(s, s.wall_s)
            out.append(s.version)
    return out


def test_trigger_criteria():
    stream = [snap(v, robot=25 * v, t=0.5 * v) for v in range(1, 21)]   # v1 at robot 25
    assert taken(SnapshotTrigger(every_versions=5), stream) == [1, 6, 11, 16]
    assert taken(SnapshotTrigger(every_steps=100), stream) == [1, 5, 9, 13, 17]
    assert taken(SnapshotTrigger(period_s=3.0), stream) == [1, 7, 13, 19]
    assert taken(SnapshotTrigger(period_s=3.0, every_versions=4), stream) == \
        [1, 5, 9, 13, 17]
    # the same version twice is never evaluated twice; a version that goes back (a learner
    # restarted from its checkpoint) starts the count again
    tr = SnapshotTrigger(every_versions=1)
    assert taken(tr, [snap(3), snap(3), snap(4), snap(2), snap(2), snap(3)]) == [3, 4, 2, 3]
    for bad in ({}, {"period_s": -1.0, "every_versions": 1}):
        with pytest.raises(ValueError):
            SnapshotTrigger(**bad)


def test_queue_keeps_the_newest_or_a_grid(tmp_path):
    meta, state = weights(agent(0))
    clock = Clock()
    live = EvaluationRun(OfflineEvaluator(ENV, 0, 1), SnapshotTrigger(every_versions=1),
                         None, queue_size=1, clock=clock)
    grid = EvaluationRun(OfflineEvaluator(ENV, 0, 1), SnapshotTrigger(every_versions=1),
                         None, queue_size=3, clock=clock)
    for v in range(1, 6):
        for run in (live, grid):
            assert run.weights(v, meta, state)
    assert [live.evaluate_next().snapshot.version, live.evaluate_next()] == [5, None]
    assert live.status()["skipped"] == 4
    assert [grid.evaluate_next().snapshot.version for _ in range(3)] == [3, 4, 5]
    assert grid.status()["skipped"] == 2 and grid.evaluate_next() is None


def test_stamps_period_poll_and_csv(tmp_path):
    a = agent(1)
    meta, state = weights(a)
    clock = Clock()
    run = EvaluationRun(OfflineEvaluator(ENV, 5, 2), SnapshotTrigger(period_s=2.0), tmp_path,
                        queue_size=10, clock=clock)
    assert run.evaluate_next() is None and run.poll() is False
    run.robot_step(30)
    run.learner_counts(env_steps=28, episode=0, stage=1, horizon=10, unknown=5)
    assert run.weights(1, meta, state)                   # the first weights: a baseline
    clock.t = 1.0
    run.robot_step(50)
    assert not run.weights(2, meta, state)               # 1 s after the last snapshot
    assert not run.poll()
    clock.t = 2.5
    assert run.poll()                                    # no new weights since: v2 is due
    assert not run.poll()
    run.learner_counts(env_steps=200, stage=2)
    clock.t = 3.0
    assert not run.weights(3, {**meta, "env_steps": 190}, state)
    clock.t = 4.6
    assert run.weights(4, {**meta, "env_steps": 190}, state)   # meta's count wins
    results = [run.evaluate_next() for _ in range(3)]
    assert run.evaluate_next() is None
    ref = evaluate(lambda o: a.act(o, explore=False), make_env(ENV), 2, 5 + EVAL_SEED_OFFSET)
    rows = read_csv(tmp_path / CSV_NAME)
    assert [(int(r["weights_version"]), int(r["robot_steps"]), int(r["env_steps"]),
             int(r["stage"]), float(r["wall_s"])) for r in rows] == \
        [(1, 30, 28, 1, 0.0), (2, 80, 28, 1, 1.0), (4, 80, 190, 2, 4.6)]
    for r, res in zip(rows, results):
        assert math.isclose(float(r["eval_return"]), ref[0], rel_tol=0, abs_tol=1e-9)
        assert float(r["eval_std"]) == res.std and int(r["episodes"]) == 2
        assert int(r["eval"]) == res.index
    st = run.status()
    assert (st["evaluations"], st["evaluated_version"], st["robot_steps"], st["pending"]) == \
        (3, 4, 80, 0)
    # resume keeps the rows and continues the index; overwrite starts the file again
    again = EvaluationRun(OfflineEvaluator(ENV, 5, 2), SnapshotTrigger(every_versions=1),
                          tmp_path, resume=True)
    assert again.weights(9, meta, state) and again.evaluate_next().index == 3
    assert [r["weights_version"] for r in read_csv(tmp_path / CSV_NAME)] == \
        ["1", "2", "4", "9"]
    EvaluationRun(OfflineEvaluator(ENV, 5, 2), SnapshotTrigger(every_versions=1), tmp_path,
                  overwrite=True)
    assert read_csv(tmp_path / CSV_NAME) == []


def test_earlier_evaluations_are_never_emptied_silently(tmp_path):
    """evals_offline.csv follows the run-directory rule: a start without resume/overwrite
    on earlier rows, or a resume of a file with other columns, is refused with one line
    naming the file, and the file is left as it was."""
    ev = OfflineEvaluator(ENV, 5, 1)
    trig = SnapshotTrigger(every_versions=1)
    path = tmp_path / CSV_NAME
    EvaluationRun(ev, trig, tmp_path)                      # a fresh directory: fine
    row = {k: 1 for k in FIELDS}
    with path.open("a") as f:
        f.write(",".join(str(row[k]) for k in FIELDS) + "\n")
    before = path.read_text()
    cases = [({}, "holds 1 evaluations of a previous run"),
             ({"resume": True, "overwrite": True}, "both set")]
    for kw, why in cases:
        with pytest.raises(SessionError) as e:
            EvaluationRun(ev, trig, tmp_path, **kw)
        assert why in str(e.value) and str(tmp_path) in str(e.value), str(e.value)
        assert "\n" not in str(e.value) and path.read_text() == before
    assert EvaluationRun(ev, trig, tmp_path, resume=True).evaluations == 1
    path.write_text("episode,env_steps,return\n0,200,-1.0\n")          # episodes.csv-like
    foreign = path.read_text()
    with pytest.raises(SessionError, match=r"evals_offline.csv: written with the columns"):
        EvaluationRun(ev, trig, tmp_path, resume=True)
    assert path.read_text() == foreign
    ev.close()


# ----------------------------------------------------------------------------- the node
def evaluator_args(out, **over) -> list[str]:
    import yaml
    params = {"out_dir": str(out), "eval_episodes": 2, "seed": 11, "eval_period_s": 0.0,
              "eval_every_versions": 1, "queue_size": 10, **over}
    args = ["--ros-args"]
    for k, v in params.items():
        args += ["-p", f"{k}:={yaml.safe_dump(v, default_flow_style=True).strip().removesuffix('...').strip()}"]
    return args


@pytest.mark.ros
def test_node_evaluates_published_weights(ros_env, tmp_path):
    from probe import Probe

    from gtmbmf_ros.wire import load_schema

    node = ros_env.spawn_node("gtmbmf_ros.nodes.evaluator", evaluator_args(tmp_path / "run"))
    probe = Probe(ros_env.domain_id)
    try:
        probe.listen("evaluation", {})
        probe.listen("evaluator_status", status=True)
        ros_env.wait_output(node, "evaluator ready", timeout=60)
        probe.wait_for(lambda: probe.messages("evaluator_status"), 30, "evaluator_status")
        s_w, s_tr = load_schema("actor_weights"), load_schema("transition")
        pub_w, pub_tr = probe.publisher("actor_weights"), probe.publisher("transition")
        probe.wait_for(lambda: pub_w.get_subscription_count() and
                       pub_tr.get_subscription_count(), 30, "the evaluator's subscriptions")
        dims = {"obs_dim": 3, "act_dim": 1}
        for i in range(7):             # 5 training transitions, 2 evaluation ones
            pub_tr.publish(s_tr.encode(
                {"seq": i, "episode": 0, "step": i, "obs": np.zeros(3), "action": [0.0],
                 "reward": -1.0, "next_obs": np.zeros(3), "terminated": 0, "truncated": 0,
                 "eval": int(i >= 5)}, dims))
        probe.wait_for(lambda: any(int(m["robot_steps"]) == 5
                                   for m in probe.messages("evaluator_status")), 30,
                       "5 robot steps counted")
        a = agent(2)
        meta, state = weights(a)
        # actor_weights keeps only the latest sample (depth 1): one message at a time
        pub_w.publish(s_w.encode({"version": 4, "meta": {**meta, "obs_dim": 5},
                                  "state": state}))
        probe.wait_for(lambda: any(m.get("dropped/actor_weights/shape") == "1"
                                   for m in probe.messages("evaluator_status")), 30,
                       "the weights for another task refused")
        pub_w.publish(s_w.encode({"version": 3, "meta": meta, "state": state}))
        [got] = probe.wait_for(lambda: probe.messages("evaluation"), 60, "an evaluation")
        ref = evaluate(lambda o: a.act(o, explore=False), make_env(ENV), 2,
                       11 + EVAL_SEED_OFFSET)
        assert (got["weights_version"], got["robot_steps"], got["episodes"]) == (3, 5, 2)
        assert math.isclose(got["eval_return"], ref[0], abs_tol=1e-9)
        assert math.isclose(got["eval_std"], ref[1], abs_tol=1e-9)
        st = probe.wait_for(lambda: next((m for m in reversed(
            probe.messages("evaluator_status")) if m["evaluations"] == "1"), None), 30,
            "the status after the evaluation")
        assert st["rejected"] == "1" and st["evaluated_version"] == "3"
        [row] = read_csv(tmp_path / "run" / CSV_NAME)
        assert row["weights_version"] == "3" and row["robot_steps"] == "5"
        assert node.poll() is None, ros_env.all_output()
    finally:
        probe.close()
    os.killpg(node.pid, signal.SIGINT)       # what Ctrl-C in a launcher does
    assert node.wait(60) == 0, ros_env.all_output()


@pytest.mark.ros
def test_node_refuses_a_config_that_never_evaluates(ros_env, tmp_path):
    node = ros_env.spawn_node("gtmbmf_ros.nodes.evaluator",
                              evaluator_args(tmp_path, eval_every_versions=0))
    assert node.wait(60) != 0
    out = ros_env.output(node)
    assert "nothing would ever be evaluated" in out and "Traceback" not in out, out


@pytest.mark.ros
def test_node_refuses_to_empty_earlier_evaluations(ros_env, tmp_path):
    """The launcher starts the evaluator first: on a directory of an earlier run without
    resume/overwrite it must refuse (as the learner does) before touching the file."""
    path = tmp_path / CSV_NAME
    path.write_text(",".join(FIELDS) + "\n" + ",".join("1" for _ in FIELDS) + "\n")
    before = path.read_text()
    node = ros_env.spawn_node("gtmbmf_ros.nodes.evaluator", evaluator_args(tmp_path))
    assert node.wait(60) != 0
    out = ros_env.output(node)
    lines = [ln for ln in out.splitlines() if ln.startswith("evaluator: refusing to start")]
    assert len(lines) == 1 and str(path) in lines[0] and "Traceback" not in out, out
    assert path.read_text() == before


def test_launcher_starts_the_evaluator_before_the_sims():
    from pathlib import Path

    from gtmbmf_ros import launch

    params = Path(__file__).resolve().parents[1] / "config" / "pendulum.yaml"
    assert launch.parse_args(["evaluator:=true"]).evaluator is True
    assert launch.parse_args([]).evaluator is False
    labels = [n for n, _ in launch.plan_graph(params, {}, 1, evaluator=True)]
    assert labels == ["learner", "evaluator", "policy", "sim"]
    plan = dict(launch.plan_graph(params, {}, 2, evaluator=True))
    cmd = plan["evaluator/env0"]
    assert cmd[cmd.index("-m") + 1] == "gtmbmf_ros.nodes.evaluator"
    assert "__ns:=/env0" in cmd and "learner_status:=/learner_status" in cmd
    assert "evaluator" not in dict(launch.plan_graph(params, {}, 1))


@pytest.mark.ros
def test_realtime_sim_waits_for_the_recorder(ros_env, tmp_path):
    """The real-time bench starts the robot only once learner, evaluator and its probe
    listen (wait_for_recorder), so every transition is counted from seq 0."""
    import yaml
    from probe import Probe

    # node-only settings in the node's own block: a -p would lose to pendulum.yaml's /sim
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({
        "/**": {"ros__parameters": {"out_dir": str(tmp_path), "eval_every": 0,
                                    "total_steps": 100}},
        "/sim": {"ros__parameters": {"lockstep": False, "control_rate": 50.0,
                                     "wait_for_recorder": True,
                                     "wait_for_learner": False}}}))     # no learner here
    sim = ros_env.spawn_node("gtmbmf_ros.nodes.sim", ["--ros-args", "--params-file", params])
    watcher = Probe(ros_env.domain_id, name="watcher")
    recorder = None
    try:
        watcher.listen("transition", {"obs_dim": 3, "act_dim": 1})
        watcher.listen("sim_status", status=True)
        watcher.wait_for(lambda: watcher.messages("sim_status"), 60, "sim_status")
        time.sleep(1.0)
        assert watcher.messages("transition") == []
        assert watcher.messages("sim_status")[-1]["sim_steps"] == "0"
        recorder = Probe(ros_env.domain_id, name="recorder")
        recorder.hold_sim()
        got = watcher.wait_for(lambda: len(watcher.messages("transition")) >= 20 and
                               watcher.messages("transition"), 60, "transitions")
        assert got[0]["seq"] == 0
    finally:
        watcher.close()
        if recorder is not None:
            recorder.close()
    assert sim.poll() is None, ros_env.all_output()


def test_realtime_config_is_the_shipped_one_with_real_time_choices():
    """config/pendulum_realtime.yaml repeats config/pendulum.yaml's settings: a drift between
    them would make the real-time results describe another configuration."""
    from pathlib import Path

    import yaml

    root = Path(__file__).resolve().parents[1]
    rt = load_config(root / "config" / "pendulum_realtime.yaml").flat()
    shipped = load_config(root / "config" / "pendulum.yaml").flat()
    assert {k: v for k, v in rt.items() if shipped[k] != v} == {
        "eval_every": 0, "eval_episodes": 10, "out_dir": "runs/pendulum_realtime",
        # the real-time learner's clock and its cheaper labels (docs/realtime.md)
        "schedule_clock": "updates", "pretrain_steps": 400, "reduce_every_steps": 200,
        "plan_every": 4, "plan_precision": "fast", "label_memory": 4,
        # the actor's loss moving to DDPG's at low H, which a fast learner reaches in a minute
        "blend_horizon": 10}
    # on that clock the same schedule as the shipped episodes (200 steps each)
    assert rt["pretrain_steps"] == shipped["pretrain_episodes"] * 200
    assert rt["reduce_every_steps"] == shipped["reduce_every"] * 200
    doc = yaml.safe_load((root / "config" / "pendulum_realtime.yaml").read_text())
    assert doc["/sim"]["ros__parameters"] == {"lockstep": False, "control_rate": 50.0}
    ev = doc["/evaluator"]["ros__parameters"]
    SnapshotTrigger(ev["eval_period_s"], 0, ev["eval_every_steps"])     # a valid trigger
    assert doc["/learner"]["ros__parameters"] == {"decoupled": True, "plan_async": True}


def test_bench_crossings_first_and_sustained():
    """bench/realtime.py and bench/wallclock.py read their targets with this rule."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import realtime
    import wallclock

    def rows(*returns):
        return [{"robot_steps": 100 * i, "eval_return": r} for i, r in enumerate(returns)]
    for crossings in (realtime.crossings, wallclock.crossings):
        first, sustained = crossings(rows(-900, -150, -250, -199, -120))
        assert (first["robot_steps"], sustained["robot_steps"]) == (100, 300)
        first, sustained = crossings(rows(-900, -150, -201))
        assert first["robot_steps"] == 100 and sustained is None
        assert crossings(rows(-900, -300)) == (None, None)
        assert crossings(rows(-200))[1]["robot_steps"] == 0       # >= -200 counts
    assert realtime.median([3.0, None, 1.0]) == 3.0 and realtime.median([None, 2.0]) is None
    assert wallclock.stats([4.0, None, 2.0, 1.0]) == {"median": 3.0, "min": 1.0, "max": None,
                                                     "never": 1, "n": 4}
