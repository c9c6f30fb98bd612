"""The three nodes as separate processes (real rclpy, loopback-only namespace)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

import graph
from probe import Probe

from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.results import read_csv

pytestmark = pytest.mark.ros
DIMS = {"obs_dim": 3, "act_dim": 1}


@pytest.fixture
def probe(ros_env):
    p = Probe(ros_env.domain_id)
    yield p
    p.close()


def test_three_node_training_run(ros_env, probe, tmp_path):
    probe.listen("transition", DIMS)
    probe.listen("policy_status", status=True)
    procs = graph.start(ros_env, tmp_path)
    assert procs["learner"].wait(480) == 0, ros_env.all_output()
    # the probe's executor can lag the run on a loaded machine: wait for what the run sent
    # (training steps + three 200-step evaluation episodes) before reading it
    want = graph.FAST["total_steps"] + 3 * 200
    probe.wait_for(lambda: len(probe.messages("transition")) >= want, 60,
                   f"the probe to hold the run's {want} transitions",
                   seen=lambda: len(probe.messages("transition")))

    sent = probe.messages("transition")
    train = [t for t in sent if not t["eval"]]
    assert [t["seq"] for t in sent] == list(range(len(sent))), "probe missed messages"
    assert len(train) == graph.FAST["total_steps"]
    assert sum(t["eval"] for t in sent) == 3 * 200          # eval blocks at 0, 2, 4 episodes

    buf = load_checkpoint(tmp_path / "checkpoint.pt")["agent"]["buffer"]["data"]
    assert buf["obs"].shape[0] == len(train)
    for name in ("obs", "action", "next_obs"):
        expect = torch.tensor(np.stack([t[name] for t in train]), dtype=torch.float32)
        assert torch.equal(buf[name], expect), name
    assert torch.equal(buf["reward"], torch.tensor([t["reward"] for t in train],
                                                   dtype=torch.float32))
    assert buf["truncated"].sum().item() == 4               # four 200-step episodes

    rows = read_csv(tmp_path / "episodes.csv")
    # (stage, H) each training episode ran at, FAST's schedule (E_p 1, H 2, E_rd 1): the
    # pre-training episode, then stage 2 at H 2, H 1 one episode later, then H 0 = stage 3
    assert [(int(r["stage"]), int(r["horizon"])) for r in rows] == [(1, 2), (2, 2), (2, 1),
                                                                     (3, 0)]
    assert [int(r["env_steps"]) for r in rows] == [200, 400, 600, 800]
    assert len(read_csv(tmp_path / "evals.csv")) == 3

    versions = [int(s["weights_version"]) for s in probe.messages("policy_status")]
    assert versions and versions[-1] > 1 and versions == sorted(versions), versions
    assert (tmp_path / "curve.png").exists()


def test_three_node_sac_run(ros_env, probe, tmp_path):
    """learner sac through the graph: the policy node takes SAC's Gaussian actor off the wire
    (none refused) and acts with it through every stage and an evaluation. With plan_overlap,
    as config/pendulum_sac.yaml: the lockstep learner's planner calls run on its thread, and
    the node still exits 0."""
    probe.listen("transition", DIMS)
    probe.listen("policy_status", status=True)
    probe.listen("learner_status", status=True)
    procs = graph.start(ros_env, tmp_path, learner="sac", total_steps=600, horizon=1,
                        eval_every=3, num_samples=8, plan_overlap=True)
    assert procs["learner"].wait(480) == 0, ros_env.all_output()
    want = 600 + 2 * 200                                    # evals at 0 and 3 episodes
    probe.wait_for(lambda: len(probe.messages("transition")) >= want, 60,
                   f"the probe to hold the run's {want} transitions",
                   seen=lambda: len(probe.messages("transition")))
    rows = read_csv(tmp_path / "episodes.csv")
    assert [(int(r["stage"]), int(r["horizon"])) for r in rows] == [(1, 1), (2, 1), (3, 0)]
    assert len(read_csv(tmp_path / "evals.csv")) == 2
    ckpt = load_checkpoint(tmp_path / "checkpoint.pt")
    assert ckpt["config"]["learn"]["learner"] == "sac" and "log_alpha" in ckpt["agent"]["sac"]
    statuses = probe.messages("policy_status")
    versions = [int(s["weights_version"]) for s in statuses]
    assert versions and versions[-1] > 1, versions
    refused = {k for s in statuses for k in s if k.startswith("dropped/actor_weights")}
    assert not refused, refused
    assert int(statuses[-1]["random_phase"]) == 0
    plans = [int(s["overlap_plans"]) for s in probe.messages("learner_status")
             if "overlap_plans" in s]
    assert plans and max(plans) > 0, plans
