"""LunarLanderContinuous-v3 through the three nodes (separate processes, real rclpy,
loopback-only namespace): config/lunar_lander.yaml on a tiny budget. The lander's crashes and
landings travel as terminated (transition and episode messages) into the learner's replay
buffer, and the budget's cut as truncated; the sim stamps its steps at Box2D's 1/50 s."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import graph
from probe import Probe

from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.results import read_csv

pytestmark = pytest.mark.ros
pytest.importorskip("Box2D", reason="the box2d extra is not installed (make venv installs it)")

CONFIG = graph.REPO / "config" / "lunar_lander.yaml"
DIMS = {"obs_dim": 8, "act_dim": 2}
TERMINAL_REWARD = 100.0     # LunarLander's reward on its terminal step: -100 crash, +100 at rest
# every stage (E_p 200 steps, then H 1 for one episode, then H 0), no evaluation; small nets.
# Stage 1 acts at random (seeded; random_steps covers it), so its crashes are the same in
# every run (at steps 62 and 212 here, the second ending stage 1): how often a learned policy
# crashes depends on which weights it holds when, i.e. on the machine's load (with E_p 50 a
# policy that had learned to hover crashed only twice in 350 steps in one CI run).
RUN = {"total_steps": 500, "random_steps": 300, "pretrain_steps": 200,
       "reduce_every_steps": 1, "horizon": 1, "num_samples": 16, "plan_batch": 8,
       "eval_every": 0}


@pytest.fixture
def probe(ros_env):
    # named recorder, with the sim's wait_for_recorder: the sim starts once this probe is
    # subscribed, so it sees the run from its first message
    p = Probe(ros_env.domain_id, name="recorder")
    p.listen("transition", DIMS)
    p.listen("episode", DIMS)
    p.hold_sim()
    yield p
    p.close()


def test_lunar_lander_three_node_run_books_terminations(ros_env, probe, tmp_path):
    procs = graph.start(ros_env, tmp_path, params_file=CONFIG, wait_for_recorder=True, **RUN)
    # ~30 s on idle cores; 2.5 steps/s was seen on 2 cores under load 19 (nice 19)
    assert procs["learner"].wait(600) == 0, ros_env.all_output()
    total = RUN["total_steps"]
    probe.wait_for(lambda: len(probe.messages("transition")) >= total, 60,
                   f"the probe to hold the run's {total} transitions",
                   seen=lambda: len(probe.messages("transition")))
    sent = probe.messages("transition")
    assert [t["seq"] for t in sent] == list(range(total)), "probe missed messages"
    assert not any(t["eval"] for t in sent)
    reward = np.array([t["reward"] for t in sent])
    term = np.array([bool(t["terminated"]) for t in sent])
    trunc = np.array([bool(t["truncated"]) for t in sent])
    # the sim flags terminated exactly where the env gave its terminal reward
    np.testing.assert_array_equal(term, np.abs(reward) == TERMINAL_REWARD)
    assert term[:RUN["random_steps"]].sum() >= 2, "too few crashes for the test to mean anything"
    assert trunc.sum() == 1 and trunc[-1], "only the budget's cut is a truncation"

    # the episode messages say the same: every one but the last crashed or landed
    probe.wait_for(lambda: len(probe.messages("episode")) >= term.sum() + 1, 30, "episodes")
    episodes = probe.messages("episode")
    assert [(bool(e["terminated"]), bool(e["truncated"])) for e in episodes] == \
        [(True, False)] * int(term.sum()) + [(bool(term[-1]), True)]

    # ... and the learner's replay buffer holds the flags it received, row for row
    buf = load_checkpoint(tmp_path / "checkpoint.pt")["agent"]["buffer"]["data"]
    assert torch.equal(buf["terminated"], torch.tensor(term, dtype=torch.float32))
    assert torch.equal(buf["truncated"], torch.tensor(trunc, dtype=torch.float32))
    for name in ("obs", "action", "next_obs"):
        expect = torch.tensor(np.stack([t[name] for t in sent]), dtype=torch.float32)
        assert torch.equal(buf[name], expect), name
    rows = read_csv(tmp_path / "episodes.csv")
    assert {r["stage"] for r in rows} == {"1", "2", "3"}, rows
    assert [int(r["length"]) for r in rows] == [int(e["length"]) for e in episodes]

    # joint_states: the two legs, stamped at the Box2D step (1/50 s) of sim time
    joints = probe.messages("joint_states")
    assert joints and all(list(m.name) == ["joint0", "joint1"] for m in joints)
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in joints]
    assert np.diff(stamps) == pytest.approx(np.full(len(stamps) - 1, 0.02), abs=1e-6)
