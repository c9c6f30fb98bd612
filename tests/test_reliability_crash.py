"""Crash safety of the learner: SIGKILL at random points, resume from the checkpoint.

The test is the sim: it publishes synthetic training transitions (all distinct, seeded) and
kills the learner 10 times after seeded random delays, some during start-up, most while it
trains or writes checkpoints (checkpoint_every 1, 25-step episodes). After each kill
checkpoint.pt must load; at each restart (resume: true) the learner must report exactly the
checkpoint's counters, stage, H and buffer size, publish exactly the checkpoint's actor, and the
next checkpoint must extend the previous one: the same rows first, then whole episodes of what
was sent, optimiser step counts that kept counting. Corrupt and foreign checkpoint files make
the learner refuse to start, naming the file, without unpickling anything.
"""
from __future__ import annotations

import os
import pickle
import random
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import torch

import graph
from probe import Probe
from reliability import (DIMS, Rows, TransitionLink, buffer_matrix, clear, row_matrix,
                         sigkill, source_counts, until)

from gtmbmf_ros.core.checkpoint import FORMAT, load_checkpoint, save_checkpoint
from gtmbmf_ros.core.results import read_csv

pytestmark = pytest.mark.ros
KILLS = 10
EP_LEN = 25
SEED = 20240611
PARAMS = {"total_steps": 10**9, "checkpoint_every": 1, "status_period": 0.2,
          "pretrain_episodes": 5, "horizon": 3, "reduce_every": 10, "learning_starts": 40,
          "random_steps": 60, "weights_every": 7, "eval_every": 0,
          "updates_per_step": 1}


@pytest.fixture
def probe(ros_env):
    p = Probe(ros_env.domain_id)
    yield p
    p.close()


def opt_steps(ckpt: dict, name: str) -> set[int]:
    """Adam's per-parameter step counts (empty before the first update)."""
    return {int(s["step"]) for s in ckpt["agent"][name]["state"].values()}


def check_checkpoint(ckpt: dict) -> None:
    """Internal consistency of one checkpoint written by the learner of this test."""
    a = ckpt["agent"]
    n = buffer_matrix(ckpt).shape[0]
    assert n % EP_LEN == 0, f"buffer holds {n} rows: a checkpoint in mid-episode"
    assert a["counters"]["env_steps"] == n == a["buffer"]["added"]
    assert a["schedule"]["episode"] == n // EP_LEN
    src = source_counts(ckpt)["."]
    assert src == {"train_episodes": n // EP_LEN, "train_steps": n, "ingested": n}
    updates = a["counters"]["updates"] * ckpt["config"]["learn"]["updates_per_step"]
    # updates_per_step critic and actor steps per update: a resumed optimiser that lost its
    # state would count from 0 again
    for name in ("opt_critic", "opt_actor"):
        assert opt_steps(ckpt, name) <= {updates}, (name, opt_steps(ckpt, name), updates)
    if updates:
        assert opt_steps(ckpt, "opt_critic") == {updates}


def test_sigkill_learner_ten_times_resumes_from_checkpoint(ros_env, probe, tmp_path):
    rng = random.Random(SEED)
    out = tmp_path / "run"
    link = TransitionLink(probe)
    probe.listen("learner_status", status=True)
    probe.listen("learner_progress", {})
    probe.listen("actor_weights", {})
    rows = Rows(SEED)
    ckpts: list[dict] = []               # checkpoint.pt after each kill
    report = []
    planted = out / ".checkpoint.pt.planted.tmp"

    def start():
        # the last learner is dead and reaped: from now on only the new one publishes, and
        # what the dead one sent that is still on its way is dropped (published before now)
        before = link.matched_total()
        clear(probe, "learner_status", "learner_progress", "actor_weights")
        # resume once there is a checkpoint; before it, replace what a learner killed before
        # its first checkpoint left
        resume = (out / "checkpoint.pt").exists()
        p = ros_env.spawn_node("gtmbmf_ros.nodes.learner", graph.ros_args(
            {**graph.FAST, **PARAMS, "out_dir": str(out), "resume": resume,
             "overwrite": not resume}))
        return p, before

    def ready(p, before) -> dict:
        """Wait for the restarted learner, check it against the last checkpoint."""
        status = until(lambda: probe.messages("learner_status"), 120, "learner_status",
                       seen=lambda: ros_env.output(p)[-3000:])[0]
        until(lambda: link.matched_total() > before, 60, "the new learner's subscription")
        last = ckpts[-1] if ckpts else None
        n = last["agent"]["buffer"]["data"]["obs"].shape[0] if last else 0
        prog = until(lambda: probe.messages("learner_progress"), 60, "learner_progress")[0]
        assert prog["ingested"] == n and prog["train_steps"] == n, (prog, n)
        if last is None:
            assert (status["episode"], status["buffer_size"]) == ("0", "0")
            return status
        a = last["agent"]
        expect = {"episode": a["schedule"]["episode"], "stage": a["schedule"]["stage"],
                  "horizon": a["schedule"]["horizon"], "buffer_size": a["buffer"]["data"]
                  ["obs"].shape[0], "env_steps": a["counters"]["env_steps"],
                  "updates": a["counters"]["updates"],
                  "weights_version": last["session"]["weights_version"] + 1}
        assert {k: int(status[k]) for k in expect} == expect, ros_env.output(p)
        # the actor it publishes at start-up is the checkpoint's, tensor for tensor
        w = until(lambda: [m for m in probe.messages("actor_weights")
                           if m["version"] == expect["weights_version"]], 60,
                  f"weights version {expect['weights_version']}",
                  seen=lambda: [m["version"] for m in probe.messages("actor_weights")])[0]
        for k, v in a["actor"].items():
            assert np.array_equal(w["state"][k], v.numpy().astype(np.float64)), k
        return status

    def ingested() -> int:
        prog = probe.messages("learner_progress")
        return prog[-1]["ingested"] if prog else -1

    def send_episode() -> list[dict]:
        batch = rows.episode_rows(EP_LEN)
        for r in batch:
            link.pub.publish(link.schema.encode(r, DIMS))
        return batch

    sent_since: list[dict] = []          # rows sent to the current learner incarnation
    for kill in range(KILLS + 1):
        if kill == 5:                    # a temp file from an interrupted write: ignored
            planted.write_bytes(b"not a checkpoint")
        p, before = start()
        # every draw is made whatever happens, so the seed alone fixes the plan
        during_startup = rng.random() < 0.2 and kill not in (5, KILLS)
        startup_delay = rng.uniform(0.3, 2.5)
        kill_after_rows = rng.randint(1, EP_LEN)     # of the last episode, ingested ...
        kill_delay = rng.uniform(0.0, 0.2)           # ... then this long (it goes on)
        sent_since = []
        if during_startup:
            time.sleep(startup_delay)    # a random moment of the start-up, not a wait
            if p.poll() is None and not probe.messages("learner_status"):
                sigkill(p)
            else:
                during_startup = False
        if not during_startup:
            ready(p, before)
            if kill == 5:
                assert not planted.exists(), "a stale temp file was not removed"
                assert "checkpoint write that never finished" in ros_env.output(p)
            base = buffer_matrix(ckpts[-1]).shape[0] if ckpts else 0
            # kills by progress, not by wall-clock: by the end of incarnation k the learner
            # has seen about 4.5 (k + 1) episodes, so checkpoints of stage 2 (episodes 5 to
            # 34) and of stage 3 (35 on) are taken however slow the machine is
            target_eps = 1 if kill == KILLS else max(
                -(-9 * (kill + 1) // 2) - base // EP_LEN, 1)
            for e in range(target_eps):
                sent_since += send_episode()
                last_ep = e == target_eps - 1
                want = base + len(sent_since) - (EP_LEN - kill_after_rows
                                                 if last_ep and kill != KILLS else 0)
                until(lambda: ingested() >= want, 120,
                      f"incarnation {kill}: {want} rows ingested",
                      seen=lambda: f"ingested {ingested()}; learner alive: {p.poll() is None}")
            if kill == KILLS:            # the last one: one more episode, then a clean stop
                break
            time.sleep(kill_delay)       # the kill lands anywhere up to the episode's end
            assert p.poll() is None, ros_env.output(p)
            sigkill(p)

        # after every kill: checkpoint.pt loads, it is complete, nothing else is taken for it
        ckpt_file = out / "checkpoint.pt"
        names = sorted(f.name for f in out.iterdir())
        strays = [n for n in names if n not in ("checkpoint.pt", "episodes.csv", "evals.csv")]
        assert all(re.fullmatch(r"\.checkpoint\.pt\.\w+\.tmp|\.\w+\.csv\.tmp", n)
                   for n in strays), names
        kind = "start-up" if during_startup else "running"
        if not ckpt_file.exists():
            assert not ckpts, "checkpoint.pt disappeared"
            report.append((kind, len(sent_since), 0))
            continue
        ckpt = load_checkpoint(ckpt_file)
        check_checkpoint(ckpt)
        prev = ckpts[-1] if ckpts else None
        new_rows = buffer_matrix(ckpt)
        n_prev = buffer_matrix(prev).shape[0] if prev else 0
        if prev is not None:
            for key in ("env_steps", "updates"):     # never backwards
                assert ckpt["agent"]["counters"][key] >= prev["agent"]["counters"][key]
            assert ckpt["session"]["weights_version"] >= prev["session"]["weights_version"]
            assert np.array_equal(new_rows[:n_prev], buffer_matrix(prev)), "rows rewritten"
            if new_rows.shape[0] > n_prev:         # the optimisers went on counting
                assert max(opt_steps(ckpt, "opt_critic")) > \
                    max(opt_steps(prev, "opt_critic"), default=0)
        added = new_rows[n_prev:]
        assert np.array_equal(added, row_matrix(sent_since[:added.shape[0]])), \
            "the checkpoint's new rows are not the episodes sent to this learner"
        ckpts.append(ckpt)
        report.append((kind, len(sent_since), added.shape[0]))

    # the last incarnation stops cleanly (SIGINT): final checkpoint, exit code 0
    os.killpg(p.pid, signal.SIGINT)
    assert p.wait(30) == 0, ros_env.output(p)
    final = load_checkpoint(out / "checkpoint.pt")
    check_checkpoint(final)
    n_last = buffer_matrix(ckpts[-1]).shape[0]
    assert np.array_equal(buffer_matrix(final)[:n_last], buffer_matrix(ckpts[-1]))
    assert np.array_equal(buffer_matrix(final)[n_last:], row_matrix(sent_since))
    episodes = [int(r["episode"]) for r in read_csv(out / "episodes.csv")]
    assert episodes == list(range(final["agent"]["schedule"]["episode"])), episodes
    stages = {ck["agent"]["schedule"]["stage"] for ck in ckpts}
    assert {2, 3} <= stages, f"kills in stages {stages} only: change the schedule"
    running = [r for r in report if r[0] == "running"]
    assert len(report) == KILLS and len(running) >= 6, report
    lost = [sent - kept for _, sent, kept in report]
    assert all(n <= EP_LEN for n in lost), report     # at most the episode in flight
    print(f"\nkills: {len(report)} ({len(report) - len(running)} during start-up), "
          f"all resumed; checkpoints checked {len(ckpts)}; final buffer "
          f"{buffer_matrix(final).shape[0]} rows; stages seen {sorted(stages)}; "
          f"rows sent-kept per kill {[(s, k) for _, s, k in report]}; lost {lost}")


# ----------------------------------------------------------------------- bad checkpoints
class Evil:
    """Unpickling this runs code (touches a file): the learner must never do it."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def _valid_checkpoint(path: Path, hidden: list[int], env_id: str | None = None) -> None:
    from gtmbmf_ros.core.agent import Agent
    from gtmbmf_ros.core.config import Config, to_dict

    cfg = Config()
    cfg.model.actor_hidden, cfg.model.critic_hidden, cfg.model.model_hidden = hidden, hidden, [8]
    agent = Agent(3, 1, np.array([-2.0]), np.array([2.0]), cfg)
    c = to_dict(cfg)
    if env_id:
        c["trainer"]["env_id"] = env_id
    save_checkpoint(path, {"agent": agent.state_dict(), "config": c,
                           "learner": {"weights_version": 0, "sources": {}}})


def test_corrupt_or_foreign_checkpoint_refused(ros_env, tmp_path):
    marker = tmp_path / "UNPICKLED"
    good = tmp_path / "good.pt"
    _valid_checkpoint(good, [32, 32])
    blob = good.read_bytes()
    cases = {
        "torn": blob[: len(blob) // 2],
        "empty": b"",
        "garbage": os.urandom(4096),
        "plain_pickle": pickle.dumps({"format": FORMAT, "agent": Evil(marker)}),
        "no_marker": None, "evil_torch": None, "other_shapes": None, "other_env": None,
    }
    procs, written = {}, {}
    for name, data in cases.items():
        out = tmp_path / name
        out.mkdir()
        ck = out / "checkpoint.pt"
        if data is not None:
            ck.write_bytes(data)
        elif name == "no_marker":
            torch.save({"agent": {"actor": torch.zeros(3)}}, ck)
        elif name == "evil_torch":
            torch.save({"format": FORMAT, "agent": Evil(marker)}, ck)
        elif name == "other_shapes":          # a checkpoint of another network size
            _valid_checkpoint(ck, [16])
        else:
            _valid_checkpoint(ck, [32, 32], env_id="Pendulum-v1")
        written[name] = ck.read_bytes()       # before the learner sees it
        procs[name] = ros_env.spawn_node("gtmbmf_ros.nodes.learner", graph.ros_args(
            {**graph.FAST, "resume": True, "out_dir": str(out)}))
    for name, p in procs.items():
        rc = p.wait(300)                      # eight learners start at once
        text = ros_env.output(p)
        ck = tmp_path / name / "checkpoint.pt"
        assert rc > 0, f"{name}: exit status {rc}: started on a bad checkpoint, or killed\n{text}"
        # one clear line that names the file (the wording is the learner's)
        assert any(str(ck) in line for line in text.splitlines()), f"{name}:\n{text}"
        assert "Traceback" not in text, f"{name}: not a clear error\n{text}"
        assert ck.read_bytes() == written[name], f"{name}: the checkpoint was changed"
        assert sorted(f.name for f in ck.parent.iterdir()) == ["checkpoint.pt"], \
            f"{name}: the refusing learner left files in out_dir"
    assert not marker.exists(), "a checkpoint was unpickled"
