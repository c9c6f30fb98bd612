"""The learning session (core/session.py) without ROS and without an env: the run-directory
rule, live parameter batches, per-source bookkeeping, whole-episode checkpoints, refusals of
foreign checkpoints, a full disk, the progress line."""
from __future__ import annotations

import errno
import os

import numpy as np
import pytest
import torch

from gtmbmf_ros.core import checkpoint as ckmod
from gtmbmf_ros.core.checkpoint import FORMAT, save_checkpoint
from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.core.session import (EnvSpaces, Session, SessionError, Transition,
                                     open_run_dir)

SPACES = EnvSpaces(3, 1, np.array([-2.0], np.float32), np.array([2.0], np.float32))
# no updates (learning_starts): these tests are about bookkeeping, which never waits for them
SMALL = {"actor_hidden": [16, 16], "critic_hidden": [16, 16], "model_hidden": [16],
         "batch_size": 16, "learning_starts": 10**6, "random_steps": 30, "num_samples": 8,
         "plan_batch": 8, "pretrain_episodes": 1, "horizon": 2, "reduce_every": 1,
         "total_steps": 100, "eval_every": 0, "eval_episodes": 1, "checkpoint_every": 1,
         "updates_per_step": 1}


class Lines:
    """A logger that keeps what it is told."""

    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, m):
        self.lines.append(("info", m))

    def warning(self, m):
        self.lines.append(("warning", m))

    def error(self, m):
        self.lines.append(("error", m))

    def text(self, level=None) -> str:
        return "\n".join(m for lv, m in self.lines if level in (None, lv))


def make(tmp_path, sources=("",), clock=None, **over) -> Session:
    cfg = load_config("config/pendulum.yaml", {**SMALL, **over})
    kw = {"clock": clock} if clock else {}
    return Session(cfg, SPACES, list(sources), out_dir=tmp_path, log=Lines(), **kw)


class Stream:
    """Distinct, seeded pendulum-shaped transitions of one source."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)
        self.seq = 0
        self.episode = 0

    def rows(self, steps: int, eval: bool = False, last: bool = True) -> list[Transition]:
        out = []
        for step in range(steps):
            obs = self.rng.normal(size=3)
            out.append(Transition(obs, self.rng.uniform(-2, 2, 1), float(-obs @ obs),
                                  obs * 0.9, False, last and step == steps - 1,
                                  self.episode, step, eval, self.seq))
            self.seq += 1
        if last and not eval:
            self.episode += 1
        return out


def feed(s: Session, source: str, rows) -> list:
    dues = []
    for t in rows:
        due = s.ingest(source, t)
        if due.checkpoint is not None:
            s.save(due.checkpoint)
        dues.append(due)
    return dues


# -- run directory -----------------------------------------------------------------------
def test_run_directory_rule(tmp_path):
    out = tmp_path / "run"
    assert open_run_dir(out, False, False) is None             # new: fine
    s = make(out)
    feed(s, "", Stream().rows(25))                              # one episode, one checkpoint
    assert (out / "checkpoint.pt").exists()
    with pytest.raises(SessionError) as e:                      # a previous run: refused
        make(out)
    msg = str(e.value)
    assert "\n" not in msg and "holds a previous run" in msg and "checkpoint.pt" in msg
    assert "resume: true" in msg and "overwrite: true" in msg
    rows_before = read_csv(out / "episodes.csv")
    assert len(rows_before) == 1                                # and nothing was touched
    with pytest.raises(SessionError, match="both set"):
        make(out, resume=True, overwrite=True)
    s = make(out, overwrite=True)                               # replaced
    assert not (out / "checkpoint.pt").exists() and read_csv(out / "episodes.csv") == []
    with pytest.raises(SessionError, match="no .*checkpoint.pt to continue"):
        make(tmp_path / "empty", resume=True)
    (tmp_path / "afile").write_text("x")
    with pytest.raises(SessionError, match="is a file"):
        make(tmp_path / "afile")
    # a directory whose logs hold no rows and no checkpoint is not a previous run
    fresh = tmp_path / "started"
    make(fresh, checkpoint_every=0)
    make(fresh)


# -- live parameters -----------------------------------------------------------------------
def test_set_params_validates_the_batch_once_and_applies_it(tmp_path):
    s = make(tmp_path, horizon=3)
    sch = s.agent.schedule
    feed(s, "", Stream().rows(25))                              # E_p = 1: imitation at H 3
    assert (sch.stage, sch.horizon) == (2, 3)
    before = (s.cfg.learn.tau, s.cfg.learn.batch_size, sch.stage, sch.horizon)
    refused = [({"horizon": 99}, "horizon must be in"),
               ({"horizon": "three"}, "expected int"), ({"horizon": True}, "expected int"),
               ({"tau": 5.0}, "above the maximum"), ({"batch_size": 1.5}, "expected int"),
               ({"buffer_size": 10}, "read-only"), ({"nope": 1}, "not a parameter"),
               ({"stage": 3, "horizon": 2}, "stage 3"), ({"stage": 2, "horizon": 0}, "stage 2"),
               ({"tau": 0.1, "stage": 4}, "stage must be")]
    for changes, why in refused:
        reason = s.set_params(changes)
        assert reason and why in reason, (changes, reason)
    assert (s.cfg.learn.tau, s.cfg.learn.batch_size, sch.stage, sch.horizon) == before
    assert s.set_params({"tau": 0.01, "horizon": 1, "actor_lr": 0.002}) is None
    assert (s.cfg.learn.tau, sch.stage, sch.horizon) == (0.01, 2, 1)
    assert s.agent.opt_actor.param_groups[0]["lr"] == 0.002
    assert s.cfg.schedule.horizon == 1            # the config shows the live H
    assert s.set_params({"horizon": 0}) is None   # H 0 alone in stage 2 ends imitation
    assert s.live() == {"stage": 3, "horizon": 0} and s.cfg.schedule.horizon == 0
    assert s.set_params({"stage": 2, "horizon": 4}) is None
    assert s.live() == {"stage": 2, "horizon": 4}
    with pytest.raises(ValueError, match="schedule's state"):
        s.agent.set_param("horizon", 2)           # not a config field to set behind its back


def test_a_horizon_change_is_checked_once(tmp_path, monkeypatch):
    """The stage/H combination (and the 0..50 range) is judged once per batch, by
    Schedule.check, whether the batch is accepted or refused."""
    s = make(tmp_path, horizon=3)
    feed(s, "", Stream().rows(25))
    calls = []
    real = type(s.agent.schedule).check
    monkeypatch.setattr(type(s.agent.schedule), "check",
                        lambda self, *a, **k: calls.append((a, k)) or real(self, *a, **k))
    for changes, ok in [({"horizon": 2}, True), ({"horizon": 51}, False),
                        ({"stage": 2, "horizon": 1, "tau": 0.02}, True), ({"tau": 0.03}, True)]:
        calls.clear()
        assert (s.set_params(changes) is None) is ok, changes
        assert len(calls) == (1 if "horizon" in changes else 0), (changes, calls)
    assert s.live() == {"stage": 2, "horizon": 1}


def test_a_live_horizon_is_what_the_planner_runs_at(tmp_path, monkeypatch):
    """The end of the horizon path: after set_params, the next imitation update calls the
    planner with that H (read from the schedule, the one place that holds it)."""
    from gtmbmf_ros.core import agent as agent_mod

    s = make(tmp_path, horizon=3, learning_starts=8)
    feed(s, "", Stream().rows(25))                          # E_p = 1: imitation at H 3
    seen = []
    real = agent_mod.plan
    monkeypatch.setattr(agent_mod, "plan", lambda states, settings, *a, **k:
                        seen.append(settings.horizon) or real(states, settings, *a, **k))
    stream = Stream(1)
    stream.episode = 1
    rows = stream.rows(25)
    feed(s, "", rows[:2])
    assert seen and set(seen) == {3}
    assert s.set_params({"horizon": 2}) is None
    seen.clear()
    feed(s, "", rows[2:4])
    assert seen and set(seen) == {2}, seen


# -- bookkeeping and whole-episode checkpoints -----------------------------------------------
def test_two_sources_interleaved_checkpoint_holds_whole_episodes_only(tmp_path):
    s = make(tmp_path, sources=("/a", "/b"), checkpoint_every=1)
    a, b = Stream(1), Stream(2)
    ra, rb = a.rows(20), b.rows(30)
    rows = [("/a", t) for t in ra[:15]] + [("/b", t) for t in rb[:10]] + \
        [("/a", t) for t in ra[15:]] + [("/b", t) for t in rb[10:25]]
    payload = None
    for name, t in rows:
        due = s.ingest(name, t)
        payload = due.checkpoint or payload
    # /a finished its episode (20 rows); /b is 25 rows into its 30-step one
    assert payload is not None
    snap = s.snapshot()
    ck_rows = snap["agent"]["buffer"]["data"]["obs"].shape[0]
    assert ck_rows == 20 == snap["agent"]["counters"]["env_steps"]
    assert snap["agent"]["buffer"]["added"] == 20
    kept = snap["agent"]["buffer"]["data"]["obs"].numpy()
    assert np.allclose(kept, np.stack([t.obs for t in ra]).astype(np.float32))
    assert snap["session"]["sources"]["/a"]["train_steps"] == 20
    assert snap["session"]["sources"]["/b"] == {"train_episodes": 0, "train_steps": 0,
                                                "eval_blocks": 0, "eval_due": 0,
                                                "ingested": 0}
    assert snap["session"]["left_out"] == {"/b": 25}
    s.save(snap, final=True)        # a named source is named in the log line
    assert "the unfinished episode of /b (25 steps) is left out" in s.log.text("info")
    p = s.progress("/b")            # the open episode counts as if it had just ended
    assert (p.ingested, p.train_episodes, p.train_steps) == (25, 1, 25)
    # the normalisers leave the open rows out too
    st = snap["agent"]["buffer"]["stats"]["reward_stats"]
    assert st["n"] == 20 and abs(float(st["sum"][0]) - sum(t.reward for t in ra)) < 1e-4
    assert len(s.agent.buffer) == 45          # training itself used every row


def test_restarted_and_lossy_streams(tmp_path):
    s = make(tmp_path)
    st = Stream()
    first = st.rows(25, last=False)[:12]
    feed(s, "", first)
    fresh = Stream(5)                        # a restarted sim: seq from 0, next episode
    fresh.episode = 1
    feed(s, "", fresh.rows(25))
    rows = read_csv(tmp_path / "episodes.csv")
    assert [int(r["length"]) for r in rows] == [12, 25]        # the broken one kept
    assert s.status()["sim_restarts"] == 1 and s.status()["broken_episodes"] == 1
    gap = fresh.rows(25)
    feed(s, "", gap[:5] + gap[8:])           # 3 messages lost
    assert s.status()["lost"] == 3
    assert sum(int(r["length"]) for r in read_csv(tmp_path / "episodes.csv")) == \
        len(s.agent.buffer)
    # the same episode index started again (step 0): the open one is closed first
    again = fresh.rows(10, last=False)       # same episode index, from step 0 again
    feed(s, "", again + fresh.rows(25))
    assert [int(r["length"]) for r in read_csv(tmp_path / "episodes.csv")][-2:] == [10, 25]


def test_a_source_whose_count_ran_behind_ends_on_the_sessions_budget(tmp_path):
    """A restarted learner books rows that reached it before its sim followed the learner's
    (stale) count: the sim then runs the whole budget again from that count. The session
    cuts the episode that reaches total_steps and learns from nothing after it."""
    s = make(tmp_path / "run", total_steps=100)
    st = Stream()
    feed(s, "", st.rows(25) + st.rows(25))
    r = make(tmp_path / "run", resume=True, total_steps=100)
    st.episode = 3
    feed(r, "", st.rows(25, last=False)[7:])    # the tail of an episode the sim gives up
    st.episode = 2                              # the sim restarts from the learner's 2
    dues = feed(r, "", st.rows(25) + st.rows(25))
    assert r.episode_plan().train_steps == 100 and [d.finished for d in dues].count(True) == 1
    rows = read_csv(tmp_path / "run" / "episodes.csv")
    assert [int(x["length"]) for x in rows] == [25, 25, 18, 25, 7]     # the last one cut
    assert len(r.agent.buffer) == 100
    assert r.agent.buffer.truncated[99] == 1 and r.agent.buffer.terminated[99] == 0
    feed(r, "", st.rows(5))                     # the sim's rows after the budget
    assert len(r.agent.buffer) == 100 and r.agent.env_steps == 100
    assert r.episode_plan().train_steps == 100 and "are booked: ignored" in r.log.text()


def test_evaluation_blocks_and_finish(tmp_path):
    s = make(tmp_path, eval_every=1, eval_episodes=2, total_steps=50)
    st = Stream()
    assert s.episode_plan().next().eval                          # an evaluation block first
    feed(s, "", st.rows(10, eval=True) + st.rows(10, eval=True))
    assert len(read_csv(tmp_path / "evals.csv")) == 1 and not s.episode_plan().next().eval
    dues = feed(s, "", st.rows(25))
    assert s.episode_plan().eval_due and not dues[-1].checkpoint  # the checkpoint waits for the eval
    dues = feed(s, "", st.rows(10, eval=True) + st.rows(10, eval=True))
    assert dues[-1].checkpoint is not None and dues[-1].evaluation["eval_return"] < 0
    dues = feed(s, "", st.rows(25) + st.rows(10, eval=True) + st.rows(10, eval=True))
    assert dues[-1].finished and s.finished
    assert "run complete" in s.log.text()
    ev = read_csv(tmp_path / "evals.csv")
    assert [int(r["episode"]) for r in ev] == [0, 1, 2]


# -- resume ------------------------------------------------------------------------------
def test_resume_refusals_are_one_line_naming_the_file(tmp_path):
    s = make(tmp_path / "run")
    feed(s, "", Stream().rows(25))
    ck = tmp_path / "run" / "checkpoint.pt"
    for over, why in [({"env_id": "Pendulum-v1"}, "env_id"), ({"algo": "ddpg"}, "algo"),
                      ({"actor_hidden": [8]}, "actor_hidden"),
                      ({"twin_critic": True}, "twin_critic")]:
        with pytest.raises(SessionError) as e:
            make(tmp_path / "run", resume=True, **over)
        assert str(ck) in str(e.value) and why in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(SessionError, match="obs_dim 3, this env has 4"):
        Session(load_config("config/pendulum.yaml", {**SMALL, "resume": True}),
                EnvSpaces(4, 1, SPACES.low, SPACES.high), out_dir=tmp_path / "run",
                log=Lines())
    with pytest.raises(SessionError, match="written for sources"):
        make(tmp_path / "run", sources=("/a", "/b"), resume=True)
    with pytest.raises(SessionError, match="capacity"):
        make(tmp_path / "run", resume=True, buffer_size=10)
    blob = ck.read_bytes()
    ck.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(SessionError, match="not a loadable"):
        make(tmp_path / "run", resume=True)
    torch.save({"format": FORMAT, "config": {"trainer": {"env_id": "x"}}}, ck)
    with pytest.raises(SessionError, match="env_id"):
        make(tmp_path / "run", resume=True)


def test_resume_continues_counts_logs_and_wall_time(tmp_path):
    t = [100.0]
    s = make(tmp_path, clock=lambda: t[0])
    st = Stream()
    feed(s, "", st.rows(25))
    t[0] += 40.0
    feed(s, "", st.rows(25) + st.rows(25, last=False)[:10])   # a third one, unfinished
    s.save(s.snapshot(), final=True)
    assert "the unfinished episode (10 steps) is left out and runs again on resume" \
        in s.log.text("info")
    with open(tmp_path / "episodes.csv", "a") as f:       # a row written after the snapshot
        f.write("2,60,-1.0,10,2,1,41.0,\n")
    t[0] = 5.0                                             # another process, another clock
    r = make(tmp_path, clock=lambda: t[0], resume=True)
    assert len(r.agent.buffer) == 50 and r.agent.env_steps == 50
    assert r.episode_plan().train_episodes == 2 and r.progress("").ingested == 50
    assert [int(x["episode"]) for x in read_csv(tmp_path / "episodes.csv")] == [0, 1]
    t[0] += 2.0
    assert r.wall_s() == pytest.approx(42.0)               # continues, does not restart
    st.episode = 2
    feed(r, "", st.rows(25))
    rows = read_csv(tmp_path / "episodes.csv")
    assert [int(x["episode"]) for x in rows] == [0, 1, 2] and float(rows[-1]["wall_s"]) >= 42
    assert sum(int(x["length"]) for x in rows) == len(r.agent.buffer) == 75


def test_v1_checkpoints_resume(tmp_path):
    """Checkpoints of the previous release (trainer's 'progress', learner's 'learner')."""
    s = make(tmp_path / "a")
    st = Stream()
    feed(s, "", st.rows(25) + st.rows(25))
    v2 = s.snapshot()
    agent = v2["agent"]
    save_checkpoint(tmp_path / "a" / "checkpoint.pt", {"agent": agent, "config": v2["config"],
                                                       "progress": {"episode": 2,
                                                                    "env_steps": 50,
                                                                    "evals": 0,
                                                                    "best_eval": -1.0}})
    _as_v1(tmp_path / "a" / "checkpoint.pt")
    r = make(tmp_path / "a", resume=True)
    assert (r.episode_plan().train_episodes, r.episode_plan().train_steps, len(r.agent.buffer)) == (2, 50, 50)
    # the learner's v1 payload, saved in the middle of an episode (its close() did that)
    feed(s, "", st.rows(25, last=False)[:7])
    full = s.agent.state_dict()
    (tmp_path / "b").mkdir()
    save_checkpoint(tmp_path / "b" / "checkpoint.pt", {
        "agent": full, "config": v2["config"],
        "learner": {"weights_version": 4, "sources": {".": {
            "train_episodes": 2, "train_steps": 50, "ingested": 57}}}})
    _as_v1(tmp_path / "b" / "checkpoint.pt")
    r = make(tmp_path / "b", resume=True)
    assert (len(r.agent.buffer), r.agent.env_steps, r.progress("").ingested) == (50, 50, 50)
    assert r.weights_version == 4 and "unfinished episode" in r.log.text("warning")


def _as_v1(path):
    payload = torch.load(path, weights_only=True)
    payload["format"] = "gtmbmf_ros-checkpoint-v1"
    torch.save(payload, path)


# -- a full disk, the progress line ------------------------------------------------------
def test_full_disk_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    s = make(tmp_path)
    feed(s, "", Stream().rows(25))
    ck = tmp_path / "checkpoint.pt"
    good = ck.read_bytes()
    real = ckmod.tempfile.mkstemp

    def full(*a, **k):           # the temp file lives on a full device
        fd, name = real(*a, **k)
        os.dup2(os.open("/dev/full", os.O_WRONLY), fd)
        return fd, name
    monkeypatch.setattr(ckmod.tempfile, "mkstemp", full)
    assert s.save(s.snapshot()) is False
    err = s.log.text("error")
    assert err == f"no space left writing {ck}; previous checkpoint kept", err
    assert ck.read_bytes() == good and not list(tmp_path.glob(".checkpoint.pt.*.tmp"))
    with pytest.raises(ckmod.CheckpointWriteError) as e:
        save_checkpoint(ck, {"x": torch.zeros(10)})
    assert e.value.errno == errno.ENOSPC


def test_a_disk_that_fills_mid_write_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    """What a real full disk does (seen on a 1.8 MB tmpfs): the write that reaches the end
    takes what fits and returns a short count, only the next one fails with ENOSPC. torch
    ignores the short count and used to end in 'enforce fail ... unexpected pos' plus a
    second traceback; it must be the same one line as any full disk."""
    import io

    s = make(tmp_path)
    feed(s, "", Stream().rows(25))
    ck = tmp_path / "checkpoint.pt"
    good = ck.read_bytes()
    room = [len(good) // 2]             # the device fills halfway through the next write

    class Filling(io.FileIO):
        def write(self, data):
            if room[0] <= 0:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            n = min(len(memoryview(data).cast("B")), room[0])
            room[0] -= n
            return super().write(memoryview(data).cast("B")[:n])
    real = os.fdopen
    monkeypatch.setattr(ckmod.os, "fdopen", lambda fd, mode="r", buffering=-1, **k:
                        Filling(fd, "wb") if mode == "wb" else real(fd, mode, buffering, **k))
    assert s.save(s.snapshot()) is False
    assert s.log.text("error") == f"no space left writing {ck}; previous checkpoint kept"
    assert ck.read_bytes() == good and not list(tmp_path.glob(".checkpoint.pt.*.tmp"))
    assert room[0] == 0                 # it did fill up mid-write


def test_progress_line_every_ten_seconds(tmp_path):
    t = [0.0]
    s = make(tmp_path, clock=lambda: t[0], eval_every=1, total_steps=1000)
    st = Stream()
    feed(s, "", st.rows(10, eval=True))
    t[0] = 5.0
    assert all(d.report is None for d in feed(s, "", st.rows(25)))
    t[0] = 10.5
    due = s.ingest("", st.rows(1, last=False)[0])
    line = due.report
    assert line and "progress: 26/1000 env steps (3%)" in line, line
    assert "steps/s" in line and "ETA 6m" in line and "stage 2 (imitation)" in line
    assert "H 2" in line and "last eval" in line, line
    assert s.report() is None                       # not again before 10 s


# -- decoupled updates (real-time sources) ----------------------------------------------------
def test_decoupled_bookkeeping_at_arrival_updates_capped_at_one_per_transition(tmp_path):
    t = [0.0]
    cfg = load_config("config/pendulum.yaml", {**SMALL, "learning_starts": 20,
                                               "pretrain_episodes": 1})
    s = Session(cfg, SPACES, [""], out_dir=tmp_path, log=Lines(), clock=lambda: t[0],
                lockstep=False, weights_every=1000, weights_period_s=1.0)
    st = Stream()
    dues = feed(s, "", st.rows(30) + st.rows(30))
    a = s.agent
    # the episodes are booked (and the schedule moved) on arrival; no update has run yet
    assert len(read_csv(tmp_path / "episodes.csv")) == 2 and a.updates == 0
    assert s.owed == 60 and s.status()["backlog"] == 60 and len(a.buffer) == 60
    assert a.schedule.stage == 2 and any(d.weights for d in dues)     # stage change
    ck = [d.checkpoint for d in dues if d.checkpoint][-1]
    assert ck["session"]["owed"] == 60                    # the debt is saved with the rows
    weights = []
    for i in range(60):
        t[0] += 0.25
        due = s.train_step()
        assert due is not None
        if due.weights:
            weights.append(t[0])
            s.actor_weights()
    assert s.train_step() is None                         # the ceiling: one per transition
    assert a.critic_steps == 60 * cfg.learn.updates_per_step and s.status()["utd"] == 1.0
    assert weights == [float(i) for i in range(1, 16)], weights   # weights_period_s
    status = s.status()
    assert status["backlog"] == 0 and status["weights_age_s"] == pytest.approx(0.0)
    assert status["utd_10s"] == float("inf")       # the last 10 s: updates, no new data
    feed(s, "", st.rows(30))                              # more data: owed again, no update
    assert s.owed == 30 and a.critic_steps == 60
    t[0] += 20.0
    s.train_step()
    assert s.status()["utd_10s"] == pytest.approx(1 / 30)    # 1 update for 30 new rows
    r = Session(load_config("config/pendulum.yaml", {**SMALL, "learning_starts": 20,
                                                     "pretrain_episodes": 1, "resume": True}),
                SPACES, [""], out_dir=tmp_path, log=Lines(), lockstep=False)
    assert r.owed == 30 and r.agent.critic_steps == 60 and len(r.agent.buffer) == 90


def test_schedule_clock_updates_waits_for_the_learner(tmp_path):
    """schedule_clock: updates. Decoupled: stage 1 ends (and H drops) only at an episode end
    once the learner has trained on pretrain_steps (reduce_every_steps) transitions, however
    many arrived; forgiven transitions were never trained on and do not count. Lockstep:
    the same as counting env steps."""
    over = {**SMALL, "learning_starts": 10, "pretrain_steps": 30, "reduce_every_steps": 30,
            "horizon": 3, "schedule_clock": "updates", "total_steps": 1000}
    s = Session(load_config("config/pendulum.yaml", over), SPACES, [""], out_dir=tmp_path,
                log=Lines(), lockstep=False, max_owed_updates=40)
    st = Stream()
    feed(s, "", st.rows(30) + st.rows(30))
    sch = s.agent.schedule
    assert sch.stage == 1 and s.owed == 40 and s.forgiven == 20    # trained on 0 of 60
    for _ in range(30):
        s.train_step()
    feed(s, "", st.rows(30))                   # trained on 30 at this episode's end
    assert (sch.stage, sch.horizon) == (2, 3) and s.schedule_clock() == 30
    feed(s, "", st.rows(30))
    assert sch.horizon == 3                    # no update since: H holds
    while s.train_step() is not None:
        pass
    feed(s, "", st.rows(30))
    assert sch.horizon == 2 and s.schedule_clock() == 70    # 150 in: 30 owed, 50 forgiven
    lock = Session(load_config("config/pendulum.yaml", over), SPACES, [""],
                   out_dir=tmp_path / "lock", log=Lines())
    feed(lock, "", st.rows(30))
    assert lock.agent.schedule.stage == 2 and lock.schedule_clock() == lock.agent.env_steps


def test_decoupled_owed_updates_capped_the_excess_forgiven_and_kept_across_resume(tmp_path):
    over = {**SMALL, "learning_starts": 20, "pretrain_episodes": 1}
    s = Session(load_config("config/pendulum.yaml", over), SPACES, [""], out_dir=tmp_path,
                log=Lines(), lockstep=False, max_owed_updates=25)
    st = Stream()
    dues = feed(s, "", st.rows(30) + st.rows(30))
    a = s.agent
    # 60 transitions, none updated yet: 25 owed at most, the other 35 forgiven
    assert len(a.buffer) == 60 and s.owed == 25 and s.forgiven == 35
    assert s.status()["backlog"] == 25 and s.status()["forgiven_updates"] == 35
    ck = [d.checkpoint for d in dues if d.checkpoint][-1]
    assert ck["session"]["owed"] == 25 and ck["session"]["forgiven"] == 35
    for _ in range(10):
        assert s.train_step() is not None
    feed(s, "", st.rows(5))                     # 15 + 5 owed: under the cap, nothing forgiven
    assert s.owed == 20 and s.forgiven == 35
    s.max_owed_updates = 8                      # lowered live: in force at once
    assert s.owed == 8 and s.forgiven == 47
    s.max_owed_updates = 0                      # no cap: every transition keeps its update
    feed(s, "", st.rows(25))
    assert s.owed == 33 and s.forgiven == 47
    t = [0.0]
    s.report_every_s = 0.0
    s.clock = lambda: t[0]
    t[0] += 1.0
    assert "47 forgiven" in s.report(force=True)
    while s.train_step() is not None:           # the ceiling still holds: no extra updates
        pass
    assert a.updates == 10 + 33
    r = Session(load_config("config/pendulum.yaml", {**over, "resume": True}), SPACES, [""],
                out_dir=tmp_path, log=Lines(), lockstep=False, max_owed_updates=10)
    saved = ckmod.load_checkpoint(tmp_path / "checkpoint.pt")["session"]
    assert saved["forgiven"] >= 35 and saved["owed"] > 10
    # the checkpoint's debt, under the lower cap: the excess forgiven on resume
    assert r.owed == 10 and r.forgiven == saved["forgiven"] + saved["owed"] - 10


@pytest.mark.parametrize("native,warned", [(False, True), (True, False)])
def test_bf16_planner_without_bf16_units_is_warned_about(tmp_path, monkeypatch, native, warned):
    from gtmbmf_ros.core import session as session_mod
    monkeypatch.setattr(session_mod, "bf16_matmul_native", lambda device: native)
    s = make(tmp_path, plan_precision="bf16")
    assert ("plan_precision bf16" in s.log.text("warning")) is warned
    assert "plan_precision" not in make(tmp_path / "fast", plan_precision="fast").log.text()
