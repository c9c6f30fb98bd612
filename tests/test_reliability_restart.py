"""Node restarts: SIGKILL the sim, the policy, then the learner, each mid-episode; the loop
recovers by itself.

A restarted sim adopts the learner's count for its source (learner_progress train_episodes,
train_steps, eval_due), so it neither re-runs the training budget nor the evaluation blocks;
the learner closes the interrupted episode (broken_episodes, sim_restarts in its status). A
restarted policy answers no observation before the learner's weights reached it
(wait_for_weights); the sim re-sends the observation meanwhile. A learner restarted from its
checkpoint (resume: true) counts fewer transitions than the sim sent; the sim follows its count
and runs the interrupted episode again. The run still ends by itself with exactly total_steps
training transitions in the buffer: everything the sims sent except the episode the learner
lost, which was run again.
"""
from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest
import torch

import graph
from probe import Probe
from reliability import DIMS, MatchedPublisher, buffer_matrix, latest, row_matrix, sigkill

from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.networks import Actor
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.wire import load_schema

pytestmark = pytest.mark.ros
EP_LEN = 200                     # the pendulum's episodes (time limit, no termination)
RECOVER_S = 120.0                # the longest a restart may take (a generous bound, not a pace)
TOTAL = 2000                     # 10 training episodes of 200 steps
# resync_after: the sim waits for a restarted learner instead of running on without it after
# 5 s (the default); a learner restart on a loaded 2-core CI machine can take far longer than
# that (process start, torch and rclpy imports), and running on is a different path from the
# one this test checks (the lost episode is run again, from its start)
RUN = {"total_steps": TOTAL, "eval_every": 2, "eval_episodes": 1, "updates_per_step": 1,
       "checkpoint_every": 1, "resync_after": RECOVER_S}


@pytest.fixture
def probe(ros_env):
    p = Probe(ros_env.domain_id)
    yield p
    p.close()


@pytest.fixture
def recorder(ros_env):
    """A probe named 'recorder' on every topic the sim publishes: a sim started with
    wait_for_recorder waits for it, so the probe sees a restarted sim's stream from seq 0."""
    p = Probe(ros_env.domain_id, name="recorder")
    for name in ("observation", "reward", "episode", "joint_states"):
        p.listen(name)
    yield p
    p.close()


def reset_obs(episode: int) -> np.ndarray:
    """The observation the sim's env gives at the reset of training episode ``episode``."""
    from gtmbmf_ros.core.config import load_config
    from gtmbmf_ros.envs import make_env

    tc = load_config(graph.PARAMS).trainer
    env = make_env(tc.env_id, seed=tc.seed)
    obs, _ = env.reset(seed=tc.seed + episode)
    env.close()
    return obs


def train(probe):
    return [t for t in probe.messages("transition") if not t["eval"]]


def mid_episode(probe, min_episode: int, what: str) -> dict:
    """Wait for a training transition at step 60..140 of training episode >= min_episode."""
    return probe.wait_for(lambda: next((t for t in reversed(train(probe))
                                        if t["episode"] >= min_episode
                                        and 60 <= t["step"] <= 140), None), 120, what)


def proc_state(pid: int) -> str:
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0]


def freeze_mid_episode(probe, procs, born: int, min_episode: int, what: str) -> dict:
    """Stop the policy (SIGSTOP) in the middle of a training episode >= min_episode; returns
    the sim's last transition, the policy left stopped: the sim waits for its command,
    re-sending the observation. The probe lags the sim on a loaded machine, so where the sim
    really is is read after the stop: once a status it published since shows two more
    re-sends, and the probe holds every step that status counts. At an episode's end or in
    an evaluation the policy goes on and a later training episode is tried. ``born``: when
    the current sim started (``time.time_ns()``; 0 for the first one)."""
    policy = procs["policy"]
    while True:
        mid_episode(probe, min_episode, what)
        os.kill(policy.pid, signal.SIGSTOP)
        probe.wait_for(lambda: proc_state(policy.pid) == "T", 30, "the policy stopped",
                       seen=lambda: proc_state(policy.pid))
        stopped = time.time_ns()
        first = probe.wait_for(lambda: probe.messages("sim_status", since=stopped), RECOVER_S,
                               "a sim_status after the policy stopped")[0]
        idle = probe.wait_for(lambda: next(
            (s for s in probe.messages("sim_status", since=stopped)
             if int(s["resends"]) >= int(first["resends"]) + 2), None), RECOVER_S,
            "the sim re-sending its observation to the stopped policy",
            seen=lambda: probe.messages("sim_status")[-1:])
        steps = int(idle["sim_steps"])
        sent = probe.wait_for(lambda: (lambda m: m if len(m) >= steps else None)(
            probe.messages("transition", since=born)), RECOVER_S,
            f"the probe to hold the {steps} steps of the sim",
            seen=lambda: len(probe.messages("transition", since=born)))
        assert len(sent) == steps, (len(sent), idle)
        last = sent[-1]
        print(f"frozen at {'eval' if last['eval'] else 'train'} episode {last['episode']} "
              f"step {last['step']} (wanted a training episode >= {min_episode})")
        if not (last["eval"] or last["terminated"] or last["truncated"]) \
                and last["episode"] >= min_episode:
            return last
        os.kill(policy.pid, signal.SIGCONT)
        min_episode = max(t["episode"] for t in sent if not t["eval"]) + 1


def test_sim_and_policy_restarts_mid_episode(ros_env, recorder, tmp_path):
    probe = recorder
    probe.listen("transition", DIMS)
    for key in ("learner_status", "sim_status", "policy_status"):
        probe.listen(key, status=True)
    args = graph.ros_args({**graph.FAST, **RUN, "out_dir": str(tmp_path),
                           "wait_for_recorder": True})
    procs = {n: ros_env.spawn_node(f"gtmbmf_ros.nodes.{n}", args)
             for n in ("learner", "policy", "sim")}
    recovery = {}

    # -- the sim dies in the middle of a training episode (1 or later) --------------------
    cut = freeze_mid_episode(probe, procs, 0, 1, "a training episode >= 1 under way")
    sigkill(procs["sim"])                # (reaped: it publishes nothing after this)
    killed_at = time.monotonic()
    dead = time.time_ns()                # old / new sim: published before / after this
    os.kill(procs["policy"].pid, signal.SIGCONT)
    procs["sim"] = ros_env.spawn_node("gtmbmf_ros.nodes.sim", args)
    first_new = probe.wait_for(
        lambda: next((t for t in probe.messages("transition", since=dead) if not t["eval"]),
                     None), RECOVER_S, "a training transition from the restarted sim",
        seen=lambda: ros_env.output(procs["sim"])[-2000:])
    recovery["sim"] = time.monotonic() - killed_at
    # the dead sim's last messages reached the probe's reader before the new sim existed
    old_all = probe.messages("transition", before=dead)
    old = [t for t in old_all if not t["eval"]]
    broken = [t for t in old if t["episode"] == cut["episode"]]
    assert broken[-1]["step"] == len(broken) - 1 == cut["step"]   # contiguous up to the kill
    assert old_all[-1]["seq"] > 0 and probe.messages("transition", since=dead)[0]["seq"] == 0
    # the restarted sim continues the learner's count: the next training episode number,
    # the budget so far, and the evaluation block that is due after an even episode count
    s = latest(probe, "sim_status", lambda s: s["resumed_train_episodes"] != "0", RECOVER_S,
               "the restarted sim's status")
    assert int(s["resumed_train_episodes"]) == cut["episode"] + 1
    # the transition in flight at the SIGKILL can reach the recorder and not the learner (the
    # learner's count is the truth the sim resumes from); more than that one would be a bug
    assert len(old) - 1 <= int(s["resumed_train_steps"]) <= len(old), (s, len(old))
    assert first_new["episode"] == cut["episode"] + 1 and first_new["step"] == 0
    assert np.allclose(first_new["obs"], reset_obs(first_new["episode"]))   # a fresh reset
    new = probe.messages("transition", since=dead)
    new_evals = [t for t in new[:next(i for i, t in enumerate(new) if not t["eval"])]
                 if t["eval"]]                       # the block before its first training step
    assert bool(new_evals) == ((cut["episode"] + 1) % RUN["eval_every"] == 0)
    st = latest(probe, "learner_status", lambda s: s["sim_restarts"] == "1", RECOVER_S,
                "learner_status after the sim restart")
    assert st["broken_episodes"] == "1" and st["lost"] == "0", st

    # -- the policy dies in the middle of a later training episode --------------------------
    sim_born = dead
    cut2 = freeze_mid_episode(probe, procs, sim_born, first_new["episode"],
                              "a training episode of the new sim")
    sigkill(procs["policy"])             # (stopped: it died where it stood)
    killed_at = time.monotonic()
    dead = time.time_ns()
    procs["policy"] = ros_env.spawn_node("gtmbmf_ros.nodes.policy", args)
    probe.wait_for(lambda: len(probe.messages("transition", since=dead)) > 5, RECOVER_S,
                   "the loop to go on with the restarted policy",
                   seen=lambda: len(probe.messages("transition", since=dead)))
    recovery["policy"] = time.monotonic() - killed_at
    ep = [t for t in train(probe) if t["episode"] == cut2["episode"]]
    assert [t["step"] for t in ep] == list(range(len(ep))), "the episode was not continued"
    s = latest(probe, "sim_status", lambda s: int(s["resends"]) >= 1, RECOVER_S,
               "the sim re-sending its observation")
    pol = latest(probe, "policy_status", lambda s: int(s["actions"]) > 0
                 and s["weights_version"] != "-1", RECOVER_S, "the new policy acting")
    # no policy_status from before the restart can show actions_without_weights either
    assert all(p["actions_without_weights"] == "0" for p in probe.messages("policy_status"))

    # -- the learner dies in the middle of a later training episode -------------------------
    cut3 = freeze_mid_episode(probe, procs, sim_born, cut2["episode"] + 1,
                              "a later training episode")
    sigkill(procs["learner"])
    killed_at = time.monotonic()
    dead = time.time_ns()
    saved = load_checkpoint(tmp_path / "checkpoint.pt")["session"]["sources"]["."]
    lost_ep = saved["train_episodes"]        # the episode in progress: its start is lost
    assert lost_ep == cut3["episode"], (saved, cut3)
    os.kill(procs["policy"].pid, signal.SIGCONT)
    procs["learner"] = ros_env.spawn_node("gtmbmf_ros.nodes.learner", graph.ros_args(
        {**graph.FAST, **RUN, "out_dir": str(tmp_path), "resume": True}))
    again = probe.wait_for(      # (the sim steps once more, then waits for the learner)
        lambda: next((t for t in probe.messages("transition", since=dead)
                      if not t["eval"] and t["step"] == 0), None), RECOVER_S,
        "training after the learner restart",
        seen=lambda: ros_env.output(procs["learner"])[-2000:])
    recovery["learner"] = time.monotonic() - killed_at
    assert (again["episode"], again["step"]) == (lost_ep, 0), \
        f"{again}\n{ros_env.all_output()[-6000:]}"                      # run again
    assert np.allclose(again["obs"], reset_obs(lost_ep))                # from its start
    s = latest(probe, "sim_status", lambda s: s["learner_restarts"] == "1", RECOVER_S,
               "the sim following the restarted learner")
    assert int(s["resumed_train_steps"]) == saved["train_steps"]

    # -- the run ends by itself, on budget ------------------------------------------------
    assert procs["learner"].wait(480) == 0, ros_env.all_output()
    ck = load_checkpoint(tmp_path / "checkpoint.pt")
    assert ck["agent"]["counters"]["env_steps"] == TOTAL
    assert ck["session"]["sources"]["."]["train_steps"] == TOTAL

    # the buffer holds every training transition the sims sent but the abandoned start of
    # the episode the learner lost (it was run again), in order
    def kept_rows():
        sent = train(probe)
        first = next(i for i, t in enumerate(sent) if t["episode"] == lost_ep)
        restart = next((i for i in range(first + 1, len(sent))
                        if sent[i]["episode"] == lost_ep and sent[i]["step"] == 0), None)
        return first, restart, [] if restart is None else sent[:first] + sent[restart:]
    # the probe can lag the run on a loaded machine: wait until it holds the run's budget
    probe.wait_for(lambda: len(kept_rows()[2]) >= TOTAL, 60,
                   f"the probe to hold the run's {TOTAL} kept training transitions",
                   seen=lambda: len(kept_rows()[2]))
    first, restart, kept = kept_rows()
    assert len(kept) == TOTAL, "training transitions lost or duplicated"
    assert np.array_equal(buffer_matrix(ck), row_matrix(kept))
    status = probe.messages("learner_status")[-1]       # the restarted learner's own counts
    assert (status["broken_episodes"], status["sim_restarts"], status["lost"]) == \
        ("0", "0", "0")
    rows = read_csv(tmp_path / "episodes.csv")
    assert [int(r["episode"]) for r in rows] == list(range(len(rows)))
    assert sum(int(r["length"]) for r in rows) == TOTAL
    # 200-step episodes but the broken one and the last, which the budget cuts short
    full, rest = divmod(TOTAL - len(broken), EP_LEN)
    assert sorted(int(r["length"]) for r in rows) == sorted(
        [len(broken)] + [EP_LEN] * full + ([rest] if rest else [])), rows
    sim_out = ros_env.output(procs["sim"])
    assert "resuming the run there" in sim_out and "run complete" in sim_out
    print("\nrecovery after SIGKILL (kill -> first new transition): "
          + ", ".join(f"{k} {v:.1f} s" for k, v in recovery.items())
          + f"; broken episode kept {len(broken)} steps; learner kill lost "
          f"{restart - first} steps (run again); {len(rows)} episodes, "
          f"{len(read_csv(tmp_path / 'evals.csv'))} evaluations; policy {pol}")


def test_policy_waits_for_weights(ros_env, probe, tmp_path):
    """No weights, no answer (the sim re-sends); weights arrive, the next one is answered.
    With wait_for_weights false the same observations get uniformly random actions."""
    probe.listen("command", DIMS)
    probe.listen("policy_status", status=True)
    args = graph.ros_args({**graph.FAST, "out_dir": str(tmp_path)})
    obs = MatchedPublisher(probe, "observation")
    pub, s_obs = obs.pub, obs.schema
    waiting = ros_env.spawn_node("gtmbmf_ros.nodes.policy", args)
    obs.wait_new(0)
    for seq in range(5):
        pub.publish(s_obs.encode({"seq": seq, "episode": 0, "step": seq, "eval": 0,
                                  "obs": [1.0, 0.0, 0.0]}, DIMS))
    st = latest(probe, "policy_status", lambda s: s["held_no_weights"] == "5", 60,
                "5 held observations")
    assert st["actions"] == "0" and st["waiting_for_weights"] == "1"
    assert probe.messages("command") == []

    actor = Actor(3, 1, [32, 32], np.array([-2.0]), np.array([2.0]))
    w = load_schema("actor_weights").encode({
        "version": 1, "state": {k: v.numpy() for k, v in actor.state_dict().items()},
        "meta": {"obs_dim": 3, "act_dim": 1, "hidden": np.array([32, 32]),
                 "act_low": np.array([-2.0]), "act_high": np.array([2.0]), "noise": 0.1,
                 "random_phase": 0}})
    wpub = probe.publisher("actor_weights")
    wpub.publish(w)
    latest(probe, "policy_status", lambda s: s["weights_version"] == "1", 60, "weights")
    pub.publish(s_obs.encode({"seq": 5, "episode": 0, "step": 5, "eval": 1,
                              "obs": [1.0, 0.0, 0.0]}, DIMS))
    cmd = probe.wait_for(lambda: probe.messages("command"), 60, "a command")
    assert [c["seq"] for c in cmd] == [5]
    with torch.no_grad():
        expect = actor(torch.tensor([[1.0, 0.0, 0.0]]))[0].numpy()
    assert np.allclose(cmd[0]["action"], expect, atol=1e-6)   # eval: mu(s) exactly
    sigkill(waiting)
    probe.node.destroy_publisher(wpub)       # its transient-local weights would reach it
    before = obs.matched_total()
    eager = ros_env.spawn_node("gtmbmf_ros.nodes.policy", graph.ros_args(
        {**graph.FAST, "out_dir": str(tmp_path), "wait_for_weights": False}))
    obs.wait_new(before)
    n = len(probe.messages("command"))
    pub.publish(s_obs.encode({"seq": 6, "episode": 0, "step": 6, "eval": 0,
                              "obs": [1.0, 0.0, 0.0]}, DIMS))
    got = probe.wait_for(lambda: probe.messages("command")[n:], 60, "an unweighted action")
    assert got[0]["seq"] == 6 and -2.0 <= got[0]["action"][0] <= 2.0
    latest(probe, "policy_status", lambda s: s["actions_without_weights"] == "1", 60,
           "the unweighted action counted")
    assert eager.poll() is None
