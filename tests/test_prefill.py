"""Pre-filling the replay buffer from recorded bags, end to end: the trainer's ``--prefill``
option and the learner node's ``prefill_bags`` parameter. A run is recorded offline (the
recorder's RunRecorder, fed the synthetic sim stream of tests/bag_synth.py: one evaluation
and three training episodes); the buffer must then hold exactly the training transitions of
the bags, value for value and in order, before anything the run itself adds; evaluation
transitions are never loaded; a resumed run does not load them a second time.
"""
from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
import pytest

import bag_synth as S
import graph
from reliability import Rows, TransitionLink, buffer_matrix, latest, row_matrix, until

from gtmbmf_ros.bags import DEFAULT_TOPICS, topic_spec
from gtmbmf_ros.bags.writer import RunRecorder
from gtmbmf_ros.core.checkpoint import load_checkpoint

# (index, eval, length, terminated): an evaluation block, then three training episodes
SPEC = ((0, 1, 4, 0), (0, 0, 5, 1), (1, 0, 6, 0), (2, 0, 7, 0))
TRAIN_ROWS = 5 + 6 + 7


def record(run_dir: Path) -> list[dict]:
    """Record SPEC's episodes into ``run_dir`` (one bag per episode); returns the episodes."""
    eps = S.episodes(spec=SPEC, seed=3)
    specs = {}
    for entry in DEFAULT_TOPICS:
        spec = topic_spec(entry)
        specs[spec.name if spec.name.startswith("/") else f"/{spec.name}"] = spec
    clock = [0]
    rec = RunRecorder(run_dir, specs, fsync=False, now_ns=lambda: clock[0], log=lambda m: None)
    for i, (key, values) in enumerate(S.events(eps)):
        clock[0] += 1_000_000
        src = 1_000_000_000_000 + i * 1_000_000
        rec.on_message(S.topic_of(key), S.encode_cdr(key, values), src, src + 300_000)
        rec.poll()
    rec.close()
    assert len([p for p in run_dir.iterdir() if p.is_dir()]) == len(SPEC)
    return eps


def bag_rows(eps: list[dict]) -> np.ndarray:
    """The training transitions of ``eps`` as buffer rows (float32): obs, action, reward,
    next_obs, terminated, truncated; straight from the synthetic values, not from a bag."""
    rows = []
    for e in eps:
        if e["eval"]:
            continue
        n = len(e["reward"])
        for k in range(n):
            last = k == n - 1
            rows.append(np.concatenate([e["obs"][k], e["action"][k], [e["reward"][k]],
                                        e["obs"][k + 1], [int(last and e["terminated"]),
                                                          int(last and e["truncated"])]]))
    return np.stack(rows).astype(np.float32)


# ------------------------------------------------------------------------------ trainer
FAST_TRAIN = ["--set", "actor_hidden=[8]", "--set", "critic_hidden=[8]",
              "--set", "model_hidden=[8]", "--set", "learning_starts=1000000",
              "--set", "eval_every=0", "--set", "checkpoint_every=1"]


def train(out: Path, *args: str) -> int:
    from gtmbmf_ros.core.trainer import main

    return main(["--config", str(graph.PARAMS), "--out", str(out), "--quiet",
                 *FAST_TRAIN, *args])


def test_trainer_prefill_loads_the_training_rows_first(tmp_path):
    eps = record(tmp_path / "bags" / "run1")
    out = tmp_path / "train"
    # a record folder (run folders below it) is accepted as well as a run or a bag folder
    assert train(out, "--prefill", str(tmp_path / "bags"), "--set", "total_steps=30") == 0
    ck = load_checkpoint(out / "checkpoint.pt")
    buf = buffer_matrix(ck)
    assert buf.shape[0] == TRAIN_ROWS + 30, buf.shape
    np.testing.assert_array_equal(buf[:TRAIN_ROWS], bag_rows(eps))
    assert ck["agent"]["counters"]["env_steps"] == 30         # bag rows are not env steps
    # the env's own steps follow: pendulum observations (cos, sin within [-1, 1])
    assert np.all(np.abs(buf[TRAIN_ROWS:, :2]) <= 1.0 + 1e-6)

    # resuming keeps the buffer from the checkpoint: the bags are not loaded again
    assert train(out, "--resume", "--prefill", str(tmp_path / "bags"),
                 "--set", "total_steps=50") == 0
    again = buffer_matrix(load_checkpoint(out / "checkpoint.pt"))
    assert again.shape[0] == TRAIN_ROWS + 50
    np.testing.assert_array_equal(again[:TRAIN_ROWS + 30], buf)


def test_trainer_prefill_twice_the_same_bags_loads_them_once(tmp_path):
    eps = record(tmp_path / "run")
    out = tmp_path / "train"
    assert train(out, "--prefill", str(tmp_path / "run"), "--prefill", str(tmp_path / "run"),
                 "--set", "total_steps=1") == 0
    buf = buffer_matrix(load_checkpoint(out / "checkpoint.pt"))
    assert buf.shape[0] == TRAIN_ROWS + 1
    np.testing.assert_array_equal(buf[:TRAIN_ROWS], bag_rows(eps))


# ------------------------------------------------------------------------------ learner
@pytest.mark.ros
def test_learner_prefill_bags_parameter(ros_env, tmp_path):
    from probe import Probe

    eps = record(tmp_path / "bags")
    out = tmp_path / "run"
    probe = Probe(ros_env.domain_id)
    try:
        probe.listen("learner_status", status=True)
        probe.listen("learner_progress", {})
        link = TransitionLink(probe)
        learner = ros_env.spawn_node("gtmbmf_ros.nodes.learner", graph.ros_args(
            {**graph.FAST, "out_dir": str(out), "total_steps": 10**6,
             "prefill_bags": [str(tmp_path / "bags")], "status_period": 0.2}))
        s = latest(probe, "learner_status", lambda s: True, 120, "learner_status")
        assert s["buffer_size"] == str(TRAIN_ROWS), s
        assert s["env_steps"] == "0", s                      # bag rows are not env steps
        link.wait_new(0)
        sent = Rows(7).episode_rows(10)
        for r in sent:
            link.send(r)
        # the sim's back-pressure counts what it sent, so bag rows are not `ingested`
        until(lambda: probe.messages("learner_progress")
              and probe.messages("learner_progress")[-1]["ingested"] == len(sent), 120,
              "the sent episode ingested",
              seen=lambda: probe.messages("learner_progress")[-1:])
        os.killpg(learner.pid, signal.SIGINT)
        assert learner.wait(60) == 0, ros_env.output(learner)
    finally:
        probe.close()
    buf = buffer_matrix(load_checkpoint(out / "checkpoint.pt"))
    assert buf.shape[0] == TRAIN_ROWS + len(sent)
    np.testing.assert_array_equal(buf[:TRAIN_ROWS], bag_rows(eps))
    np.testing.assert_array_equal(buf[TRAIN_ROWS:], row_matrix(sent))
