"""Malformed messages on every subscribed topic: counted, dropped, nodes keep running."""
from __future__ import annotations

import array
import copy
import math

import numpy as np
import pytest

import graph
from feed import DIMS, Feeder
from probe import Probe

from gtmbmf_ros.wire import encode_weights, load_schema

pytestmark = pytest.mark.ros


def malformed(schema: str, values: dict, dims=DIMS) -> dict:
    """Three broken variants of a valid message: wrong layout, wrong size, NaN."""
    good = load_schema(schema).encode(values, dims)
    layout = copy.deepcopy(good)
    layout.layout.dim[0].label = "bogus"
    size = copy.deepcopy(good)
    size.data = array.array("d", list(good.data)[:-1])
    nan = copy.deepcopy(good)
    data = list(good.data)
    data[-1] = math.nan
    nan.data = array.array("d", data)
    return {"layout": layout, "size": size, "nonfinite": nan}


def drops(status: dict, topic: str) -> dict:
    prefix = f"dropped/{topic}/"
    return {k[len(prefix):]: int(v) for k, v in status.items() if k.startswith(prefix)}


def latest(probe, key, pred, what):
    return probe.wait_for(lambda: next((s for s in reversed(probe.messages(key)) if pred(s)),
                                       None), 60, what,
                          seen=lambda: (probe.messages(key) or ["nothing"])[-1])


@pytest.fixture
def probe(ros_env):
    p = Probe(ros_env.domain_id)
    yield p
    p.close()


def send(probe, topic_schema, msgs, topic=None, subscribers=1, counted=None):
    """Publish ``msgs`` once ``subscribers`` matched. ``counted(k)``: wait after the k-th
    (1-based) until the node counts it, for a depth-1 topic where the next would replace it."""
    pub = probe.publisher(topic_schema, topic)
    probe.wait_for(lambda: pub.get_subscription_count() >= subscribers, 60,
                   f"{topic_schema} subscriber")
    for k, m in enumerate(msgs, 1):
        pub.publish(m)
        if counted is not None:
            counted(k)


def test_sim_and_policy_drop_malformed_input(ros_env, probe, tmp_path):
    procs = graph.start(ros_env, tmp_path, nodes=("sim", "policy"))   # no learner: sim waits
    for key in ("sim_status", "policy_status"):
        probe.listen(key, status=True)
    probe.listen("command", {"obs_dim": 3, "act_dim": 1})
    bad_cmd = malformed("command", {"seq": 0, "action": [0.5]})
    bad_prog = malformed("learner_progress", {"ingested": 0, "episode": 0, "train_episodes": 0,
                                              "train_steps": 0, "eval_due": 0}, None)
    send(probe, "command", bad_cmd.values(), subscribers=2)   # the sim and this probe
    send(probe, "learner_progress", bad_prog.values())
    s = latest(probe, "sim_status", lambda s: len(drops(s, "command")) == 3
               and len(drops(s, "learner_progress")) == 3, "sim drop counters")
    assert drops(s, "command") == {"layout": 1, "size": 1, "nonfinite": 1}
    assert s["sim_steps"] == "0" and s["waiting"] == "1"      # nothing stepped, still waiting

    obs = {"seq": 0, "episode": 0, "step": 0, "obs": [1.0, 0.0, 0.0], "eval": 0}
    send(probe, "observation", malformed("observation", obs).values())
    w = encode_weights({"net.0.weight": np.ones((2, 3))}, 1, {"obs_dim": 3})
    w_nan = copy.deepcopy(w)
    w_nan.data = array.array("d", [*list(w.data)[:-1], math.nan])
    w_label = copy.deepcopy(w)
    w_label.layout.dim[-1].label = "net.0.weight:9x9"
    # depth-1 history: each one counted before the next can replace it
    send(probe, "actor_weights", [w_nan, w_label, w],   # w: meta the actor cannot be built from
         counted=lambda k: latest(probe, "policy_status",
                                  lambda s: sum(drops(s, "actor_weights").values()) >= k,
                                  f"weights message {k} counted"))
    s = latest(probe, "policy_status",
               lambda s: sum(drops(s, "observation").values()) == 3
               and sum(drops(s, "actor_weights").values()) == 3, "policy drop counters")
    assert drops(s, "observation") == {"layout": 1, "size": 1, "nonfinite": 1}
    assert s["weights_version"] == "-1" and s["actions"] == "0"
    assert probe.messages("command") == []
    assert all(p.poll() is None for p in procs.values()), ros_env.all_output()


def test_learner_drops_malformed_transitions_buffer_unchanged(ros_env, probe, tmp_path):
    procs = graph.start(ros_env, tmp_path, nodes=("learner",), total_steps=100_000)
    probe.listen("learner_status", status=True)
    feed = Feeder(probe)
    feed.episode_of(50)
    good = feed.values(0, False)
    bad = list(malformed("transition", good).values())
    flag = dict(good, terminated=1)
    msg = load_schema("transition").encode(flag, DIMS)
    msg.data[DIMS["obs_dim"] * 2 + DIMS["act_dim"] + 4] = 0.5       # terminated = 0.5
    bad.append(msg)
    send(probe, "transition", bad)
    s = latest(probe, "learner_status", lambda s: sum(drops(s, "transition").values()) == 4,
               "learner drop counters")
    assert drops(s, "transition") == {"layout": 1, "size": 1, "nonfinite": 1, "range": 1}
    assert s["buffer_size"] == "50" and s["env_steps"] == "50"
    feed.episode_of(10)                                   # still learning afterwards
    assert latest(probe, "learner_status", lambda s: s["buffer_size"] == "60", "buffer 60")
    assert procs["learner"].poll() is None
