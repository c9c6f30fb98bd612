"""One checkpoint format for both ways of training, and exact resume on the ROS graph.

A run of the real 3-node graph resumes in the in-process trainer; a trainer run resumes on the
graph. There, the learner is stopped with SIGINT in the middle of an episode while sim and
policy go on (the case that used to keep the interrupted episode's first steps and then run it
again): its final checkpoint holds whole episodes only, the sim runs the interrupted episode
again from its start, and the run ends with exactly total_steps training transitions, each
episode once in episodes.csv, wall_s going on across the stop.
"""
from __future__ import annotations

import os
import re
import signal

import numpy as np
import pytest

import graph
from probe import Probe
from reliability import buffer_matrix

from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.config import load_config, spec_by_name
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.core.trainer import Trainer

pytestmark = pytest.mark.ros
DIMS = {"obs_dim": 3, "act_dim": 1}
RECOVER_S = 30.0


@pytest.fixture
def probe(ros_env):
    p = Probe(ros_env.domain_id)
    yield p
    p.close()


def trainer(out, **over):
    """The in-process trainer with the graph's FAST settings (config fields only)."""
    cfg = {k: v for k, v in {**graph.FAST, **over}.items() if k in spec_by_name()}
    return Trainer(load_config(graph.PARAMS, cfg), out, quiet=True)


def books(out, total: int) -> list[dict]:
    ck = load_checkpoint(out / "checkpoint.pt")
    rows = read_csv(out / "episodes.csv")
    assert [int(r["episode"]) for r in rows] == list(range(len(rows))), "an episode twice"
    assert sum(int(r["length"]) for r in rows) == buffer_matrix(ck).shape[0] == total
    assert ck["agent"]["counters"]["env_steps"] == total
    assert ck["session"]["sources"]["."]["train_steps"] == total
    walls = [float(r["wall_s"]) for r in rows]
    assert walls == sorted(walls), walls
    return rows


def test_graph_checkpoint_resumes_in_the_trainer(ros_env, tmp_path):
    procs = graph.start(ros_env, tmp_path, total_steps=400)
    assert procs["learner"].wait(240) == 0, ros_env.all_output()
    assert "final checkpoint written" in ros_env.output(procs["learner"])
    half = load_checkpoint(tmp_path / "checkpoint.pt")
    p = trainer(tmp_path, total_steps=800, resume=True).train()
    assert (p.episode, p.env_steps) == (4, 800)
    books(tmp_path, 800)
    ck = load_checkpoint(tmp_path / "checkpoint.pt")
    assert np.array_equal(buffer_matrix(ck)[:400], buffer_matrix(half))     # extended
    assert [int(r["episode"]) for r in read_csv(tmp_path / "evals.csv")] == [0, 2, 4]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=lambda s: s.name)
def test_trainer_checkpoint_resumes_on_the_graph_and_sigint_mid_episode(ros_env, probe,
                                                                       tmp_path, sig):
    """SIGINT: the learner's final checkpoint; SIGKILL: the last periodic one (here the
    trainer's). Either way the interrupted episode runs again once and the run ends exactly."""
    trainer(tmp_path, total_steps=400).train()
    probe.listen("transition", DIMS)
    args = {"total_steps": 800, "resume": True, "resync_after": RECOVER_S}
    procs = graph.start(ros_env, tmp_path, **args)
    # the sim adopts the trainer's count and runs training episode 2 first
    cut = probe.wait_for(lambda: next((t for t in probe.messages("transition")
                                       if not t["eval"] and t["step"] >= 60), None), 120,
                         "training on the graph")
    assert cut["episode"] == 2, cut
    os.killpg(procs["learner"].pid, sig)
    code = procs["learner"].wait(60)
    out = ros_env.output(procs["learner"])
    if sig == signal.SIGINT:
        assert code == 0, out
        assert "final checkpoint written" in out and "left out and runs again" in out, out
    else:
        assert code == -signal.SIGKILL, out
    ck = load_checkpoint(tmp_path / "checkpoint.pt")
    assert buffer_matrix(ck).shape[0] == 400 == ck["agent"]["counters"]["env_steps"]
    assert ck["session"]["sources"]["."]["train_episodes"] == 2
    wall = ck["session"]["wall_s"]
    n_before = len(probe.messages("transition"))
    first = procs["learner"]
    procs["learner"] = ros_env.spawn_node("gtmbmf_ros.nodes.learner", graph.ros_args(
        {**graph.FAST, **args, "out_dir": str(tmp_path)}))
    again = probe.wait_for(lambda: next((t for t in probe.messages("transition")[n_before:]
                                         if not t["eval"] and t["step"] == 0), None),
                           RECOVER_S * 3, "the interrupted episode again")
    assert again["episode"] == 2, again               # run again, from its start
    assert procs["learner"].wait(240) == 0, ros_env.all_output()
    rows = books(tmp_path, 800)
    assert len(rows) == 4 and all(int(r["length"]) == 200 for r in rows)
    assert float(rows[2]["wall_s"]) >= wall
    assert [int(r["episode"]) for r in read_csv(tmp_path / "evals.csv")] == [0, 2, 4]
    # the learners' logs name the graph's episodes as episodes.csv does (the trainer ran 0, 1)
    logged = [(int(m[1]), int(m[2])) for p in (first, procs["learner"])
              for m in re.finditer(r"\]: episode (\d+) return .* steps (\d+)",
                                   ros_env.output(p))]
    assert logged == [(int(r["episode"]), int(r["env_steps"])) for r in rows[2:]], logged


def test_learner_run_directory_rule(ros_env, tmp_path):
    """The learner node follows the session's rule: resume without a checkpoint and a start
    into a previous run are refused with one line; overwrite replaces the run."""
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "episodes.csv").write_text("episode,env_steps\n0,200\n")
    cases = {"empty": {"resume": True}, "old": {}, "replaced": {"overwrite": True}}
    (tmp_path / "replaced").mkdir()
    (tmp_path / "replaced" / "evals.csv").write_text("episode,env_steps\n0,0\n")
    procs = {name: ros_env.spawn_node("gtmbmf_ros.nodes.learner", graph.ros_args(
        {**graph.FAST, **over, "out_dir": str(tmp_path / name)})) for name, over in cases.items()}
    for name in ("empty", "old"):
        assert procs[name].wait(120) == 2, ros_env.output(procs[name])
        text = ros_env.output(procs[name])
        lines = [ln for ln in text.splitlines() if "refusing to start" in ln]
        assert len(lines) == 1 and lines[0].startswith("learner: refusing to start: "), text
        assert "Traceback" not in text, text
        assert str(tmp_path / name) in lines[0], lines
    assert "no " in ros_env.output(procs["empty"]) and "to continue" in \
        ros_env.output(procs["empty"])
    assert "holds a previous run (episodes.csv)" in ros_env.output(procs["old"])
    ros_env.wait_output(procs["replaced"], "learner ready", 120)
    assert read_csv(tmp_path / "replaced" / "evals.csv") == []
    assert (tmp_path / "old" / "episodes.csv").read_text() == "episode,env_steps\n0,200\n"
