"""A real-time source (the test, publishing 250 transitions a second whatever the learner does,
as a fast robot would) feeding a learner with ``decoupled: true`` that cannot keep up: every
transition goes into the buffer (none dropped for backlog), updates lag but never exceed one
update() per transition, learner_status reports the achieved UTD, the backlog and the age of
the last weights, the episode books stay exact, and the run ends once every owed update ran."""
from __future__ import annotations

import time

import numpy as np
import pytest

import graph
from probe import Probe
from reliability import DIMS, Rows, TransitionLink, buffer_matrix, row_matrix

from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.results import read_csv

pytestmark = pytest.mark.ros
UPS, HZ, EPISODES, EP_LEN = 4, 250.0, 3, 200
# the source must outrun the learner on any machine CI gets: four imitation updates (K 256 on
# 16 states) per transition take well over the 4 ms a transition has at 250 Hz (at 50 Hz with
# K 128 a fast CI machine nearly kept up: backlog 11)
RUN = {"total_steps": EPISODES * EP_LEN, "eval_every": 0, "updates_per_step": UPS,
       "num_samples": 256, "decoupled": True, "weights_period_s": 0.5, "status_period": 0.25,
       "checkpoint_every": 1, "weights_every": 10_000}     # weights by the period only


def test_realtime_source_decoupled_learner(ros_env, tmp_path):
    probe = Probe(ros_env.domain_id)
    try:
        probe.listen("learner_status", status=True)
        link = TransitionLink(probe)
        learner = ros_env.spawn_node("gtmbmf_ros.nodes.learner", graph.ros_args(
            {**graph.FAST, **RUN, "out_dir": str(tmp_path)}))
        link.wait_new(0, 120)
        rows, sent = Rows(3), []
        t0 = time.monotonic()
        for _ in range(EPISODES):
            for r in rows.episode_rows(EP_LEN):
                link.send(r)
                sent.append(r)
                time.sleep(max(0.0, t0 + len(sent) / HZ - time.monotonic()))
        sent_s = time.monotonic() - t0
        assert learner.wait(400) == 0, ros_env.all_output()
        took = time.monotonic() - t0
        status = probe.messages("learner_status")
    finally:
        probe.close()
    out = ros_env.output(learner)
    ck = load_checkpoint(tmp_path / "checkpoint.pt")
    assert np.array_equal(buffer_matrix(ck), row_matrix(sent)), "not every row, in order"
    assert [int(r["length"]) for r in read_csv(tmp_path / "episodes.csv")] == [EP_LEN] * 3
    c = ck["agent"]["counters"]
    assert c["env_steps"] == len(sent) and ck["session"]["owed"] == 0
    # every transition had its update() by the end (those that ran while fewer than
    # learning_starts rows were in the buffer did nothing)
    n = len(sent)
    assert (n - graph.FAST["learning_starts"]) * UPS <= c["critic_steps"] <= n * UPS, c
    busy = [s for s in status if int(s["backlog"]) > 0]
    assert max(int(s["backlog"]) for s in status) > 20, \
        "the learner kept up: make the updates slower for this test"
    assert all(float(s["utd"]) <= UPS for s in status), "more updates than the ceiling"
    assert {"utd_10s", "utd", "backlog", "weights_age_s"} <= set(status[-1])
    assert not any(k.startswith("dropped/") for s in status for k in s), status[-1]
    assert all(s["lost"] == "0" for s in status)
    # while the updates lag, fresh weights go out every weights_period_s (slack: one update
    # and a status period on a loaded machine)
    ages = sorted(float(s["weights_age_s"]) for s in busy)
    assert ages[len(ages) // 2] <= 2.0, ages
    assert "updates owed" in out, out[-3000:]
    print(f"\nreal-time {HZ:.0f} Hz, decoupled learner: {n} transitions in {sent_s:.1f} s, 0 "
          f"dropped, max backlog {max(int(s['backlog']) for s in status)}, median weights "
          f"age while behind {ages[len(ages) // 2]:.2f} s, run done {took:.0f} s after the "
          f"first transition")
