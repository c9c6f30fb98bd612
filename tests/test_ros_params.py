"""`ros2 param set` on the learner, through the SetParameters services (what ros2cli calls)."""
from __future__ import annotations

import pytest

import graph
from feed import Feeder
from probe import Probe

from gtmbmf_ros.core.results import read_csv

pytestmark = pytest.mark.ros


@pytest.fixture
def learner(ros_env, tmp_path):
    procs = graph.start(ros_env, tmp_path, nodes=("learner",), total_steps=100_000,
                        reduce_every=3, horizon=2)
    probe = Probe(ros_env.domain_id)
    probe.listen("learner_status", status=True)
    yield probe, procs["learner"], tmp_path
    probe.close()


def get(probe, *names):
    return probe.get_params("/learner", list(names))


def test_describe_and_list_are_meaningful(learner):
    probe, _, _ = learner
    from rcl_interfaces.srv import DescribeParameters, ListParameters
    names = probe.call(ListParameters, "/learner/list_parameters",
                       ListParameters.Request()).result.names
    for n in ("horizon", "stage", "reduce_every", "num_samples", "pretrain_episodes",
              "actor_lr", "critic_lr", "batch_size", "updates_per_step", "checkpoint_every"):
        assert n in names, n
    d = probe.call(DescribeParameters, "/learner/describe_parameters",
                   DescribeParameters.Request(names=["horizon", "actor_lr", "buffer_size"])
                   ).descriptors
    assert "planning horizon" in d[0].description
    assert (d[0].integer_range[0].from_value, d[0].integer_range[0].to_value) == (0, 50)
    assert d[1].floating_point_range[0].to_value == 1.0
    assert d[2].read_only
    assert get(probe, "horizon", "stage", "batch_size") == {"horizon": 2, "stage": 1,
                                                            "batch_size": 32}


def test_valid_changes_take_effect_invalid_ones_are_refused(learner):
    probe, proc, out = learner
    feed = Feeder(probe)
    feed.episode_of()                                   # E_p = 1: now imitation at H = 2
    assert get(probe, "stage", "horizon") == {"stage": 2, "horizon": 2}

    [r] = probe.set_params("/learner", {"horizon": 3})
    assert r.successful, r.reason
    feed.episode_of()
    rows = read_csv(out / "episodes.csv")
    assert (rows[-1]["stage"], rows[-1]["horizon"]) == ("2", "3")   # used, not reduced yet

    refused = {"horizon": 99, "batch_size": 0, "actor_lr": float("nan"),
               "buffer_size": 10, "actor_hidden": [8], "algo": "ddpg", "planner": "icem",
               "plan_iterations": 0}
    before = get(probe, *refused, "stage")
    for name, value in refused.items():
        [r] = probe.set_params("/learner", {name: value})
        assert not r.successful and r.reason, name
    [r] = probe.set_params("/learner", {"horizon": "three"})      # wrong type
    assert not r.successful and "type" in r.reason.lower()
    r = probe.set_params_atomically("/learner", {"stage": 3, "horizon": 3})  # inconsistent
    assert not r.successful and "stage 3" in r.reason
    assert get(probe, *refused, "stage") == before
    # rclpy itself refuses type/range/read-only violations; the node's own validation
    # (the inconsistent stage/horizon pair) is counted in the status
    status = probe.wait_for(lambda: [s for s in probe.messages("learner_status")
                                     if int(s["refused_params"]) >= 1], 60, "status")
    assert status[-1]["horizon"] == "3"

    # the planner is live too: an imitation episode labelled by CEM
    r = probe.set_params_atomically("/learner", {"planner": "cem", "plan_iterations": 2})
    assert r.successful, r.reason
    feed.episode_of()
    assert get(probe, "planner", "plan_iterations") == {"planner": "cem", "plan_iterations": 2}
    assert proc.poll() is None

    [r] = probe.set_params("/learner", {"reduce_every": 1})         # E_rd live
    assert r.successful, r.reason
    feed.episode_of()
    assert get(probe, "stage", "horizon") == {"stage": 2, "horizon": 2}
    r = probe.set_params_atomically("/learner", {"stage": 3, "horizon": 0})
    assert r.successful, r.reason
    feed.episode_of()
    rows = read_csv(out / "episodes.csv")
    assert (rows[-1]["stage"], rows[-1]["horizon"]) == ("3", "0")
    r = probe.set_params_atomically("/learner", {"stage": 2, "horizon": 1})
    assert r.successful, r.reason
    [r] = probe.set_params("/learner", {"horizon": 0})      # H = 0 in stage 2 ends imitation
    assert r.successful, r.reason
    assert get(probe, "stage", "horizon") == {"stage": 3, "horizon": 0}
    assert proc.poll() is None
