"""Exact resume of the in-process trainer: a run stopped between episodes and resumed is the
uninterrupted run, row for row; a run stopped anywhere (SIGINT, SIGTERM, SIGKILL) and resumed
keeps the books: buffer rows == the steps of the episodes in episodes.csv, no episode twice,
the run ends at exactly total_steps, wall_s goes on."""
from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.core.trainer import Trainer

ROOT = Path(__file__).resolve().parents[1]
# every stage in 600 steps (three 200-step episodes), small and fast
TINY = {"actor_hidden": [32, 32], "critic_hidden": [32, 32], "model_hidden": [32],
        "batch_size": 32, "learning_starts": 64, "random_steps": 100, "num_samples": 8,
        "plan_batch": 16, "pretrain_episodes": 1, "horizon": 1, "reduce_every": 1,
        "updates_per_step": 1, "eval_every": 1, "eval_episodes": 1, "checkpoint_every": 1,
        "seed": 4}


def train(out: Path, stop=None, quiet=True, **over):
    cfg = load_config(ROOT / "config/pendulum.yaml", {**TINY, **over})
    return Trainer(cfg, out, quiet=quiet).train(stop)


def logged_episodes(text: str) -> list[tuple[int, int]]:
    """(episode, env steps) of the session's "episode N return ... steps S" log lines
    (the progress bar redraws with carriage returns between them)."""
    lines = (re.fullmatch(r"episode (\d+) return .* steps (\d+)", x.strip())
             for x in re.split(r"[\r\n]", text))
    return [(int(m[1]), int(m[2])) for m in lines if m]


def table(path: Path, drop=("wall_s",)) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in drop} for r in read_csv(path)]


def books(out: Path, total: int) -> list[dict]:
    """The invariants of a finished run; returns episodes.csv."""
    ck = load_checkpoint(out / "checkpoint.pt")
    rows = read_csv(out / "episodes.csv")
    n = ck["agent"]["buffer"]["data"]["obs"].shape[0]
    assert [int(r["episode"]) for r in rows] == list(range(len(rows))), "an episode twice"
    assert sum(int(r["length"]) for r in rows) == n == total, (n, total)
    assert ck["agent"]["counters"]["env_steps"] == total
    assert ck["session"]["sources"]["."]["train_steps"] == total
    walls = [float(r["wall_s"]) for r in rows]
    assert walls == sorted(walls), f"wall_s went back: {walls}"
    return rows


def test_stopped_between_episodes_and_resumed_is_the_uninterrupted_run(tmp_path):
    train(tmp_path / "straight", total_steps=600)
    train(tmp_path / "stopped", total_steps=400)
    train(tmp_path / "stopped", total_steps=600, resume=True)
    for name in ("episodes.csv", "evals.csv"):
        a, b = table(tmp_path / "straight" / name), table(tmp_path / "stopped" / name)
        assert a == b, name
    books(tmp_path / "stopped", 600)
    assert {r["stage"] for r in read_csv(tmp_path / "straight" / "episodes.csv")} == \
        {"1", "2", "3"}


def test_stopped_mid_imitation_with_label_memory_is_the_uninterrupted_run(tmp_path):
    # the stop falls between H 2 and H 1: the memory of labels spans it and must come back
    over = {"horizon": 2, "updates_per_step": 2, "plan_every": 2, "label_memory": 3}
    train(tmp_path / "straight", total_steps=800, **over)
    train(tmp_path / "stopped", total_steps=400, **over)
    train(tmp_path / "stopped", total_steps=800, resume=True, **over)
    for name in ("episodes.csv", "evals.csv"):
        a, b = table(tmp_path / "straight" / name), table(tmp_path / "stopped" / name)
        assert a == b, name
    stages = [r["stage"] for r in read_csv(tmp_path / "straight" / "episodes.csv")]
    assert stages == ["1", "2", "2", "3"], stages


def test_stopped_mid_imitation_with_plan_overlap_is_the_uninterrupted_run(tmp_path):
    # a planner call is in flight at the stop: the checkpoint keeps its labels and the
    # worker's generator, so the resumed run fits what the uninterrupted one does
    over = {"horizon": 2, "updates_per_step": 2, "plan_overlap": True}
    train(tmp_path / "straight", total_steps=800, **over)
    train(tmp_path / "stopped", total_steps=400, **over)
    ck = load_checkpoint(tmp_path / "stopped" / "checkpoint.pt")
    assert ck["agent"]["plan_overlap"]["labels"] is not None
    train(tmp_path / "stopped", total_steps=800, resume=True, **over)
    for name in ("episodes.csv", "evals.csv"):
        a, b = table(tmp_path / "straight" / name), table(tmp_path / "stopped" / name)
        assert a == b, name


def test_stopped_mid_episode_resumes_that_episode_once(tmp_path, capsys):
    out = tmp_path / "run"
    agent = {}

    def stop():
        return agent["t"].agent.env_steps >= 290

    cfg = load_config(ROOT / "config/pendulum.yaml", {**TINY, "total_steps": 600})
    t = agent["t"] = Trainer(cfg, out, quiet=False)
    p = t.train(stop)
    assert p.stopped and p.env_steps == 290
    ck = load_checkpoint(out / "checkpoint.pt")
    assert ck["agent"]["buffer"]["data"]["obs"].shape[0] == 200     # the whole episode only
    assert ck["agent"]["counters"]["env_steps"] == 200
    assert ck["session"]["left_out"] == {".": 90}
    wall = ck["session"]["wall_s"]
    p = train(out, total_steps=600, resume=True, quiet=False)
    assert not p.stopped and p.env_steps == 600
    rows = books(out, 600)
    assert len(rows) == 3 and float(rows[1]["wall_s"]) >= wall
    # the log names the episodes as episodes.csv does, across the stop (each once)
    assert logged_episodes(capsys.readouterr().out) == \
        [(int(r["episode"]), int(r["env_steps"])) for r in rows]


def test_a_mismatched_checkpoint_is_refused_by_the_trainer_cli_with_one_line(tmp_path):
    out = tmp_path / "run"
    train(out, total_steps=200)
    ck = out / "checkpoint.pt"
    blob = ck.read_bytes()
    for sets, why in [(["algo=ddpg"], "written for algo 'gtmbmf', this run has 'ddpg'"),
                      (["critic_hidden=[16]"], "written for critic_hidden [32, 32]"),
                      (["critic_layer_norm=true"],
                       "written for critic_layer_norm False, this run has True")]:
        sets = [a for k, v in TINY.items() for a in ("--set", f"{k}={v}")] + \
            [a for x in sets for a in ("--set", x)]
        r = subprocess.run([sys.executable, "-m", "gtmbmf_ros.core.trainer", "--quiet",
                            "--out", str(out), "--config", str(ROOT / "config/pendulum.yaml"),
                            *sets, "--resume"], cwd=ROOT, capture_output=True, text=True,
                           timeout=300)
        text = r.stdout + r.stderr
        assert r.returncode == 2 and "Traceback" not in text, text
        assert len(text.strip().splitlines()) == 1, text
        assert str(ck) in text and why in text, text
        assert ck.read_bytes() == blob


def test_a_final_checkpoint_that_cannot_be_written_is_not_success(tmp_path, monkeypatch,
                                                                    capsys):
    """The run's only copy of its last episodes is the final checkpoint: when it cannot be
    written (full disk: one error line, the previous checkpoint kept), the trainer says so and
    exits 1, so a script or the launcher never reads the run as complete."""
    from gtmbmf_ros.core import session as session_mod
    from gtmbmf_ros.core import trainer as trainer_mod

    real = session_mod.Session.save

    def save(self, payload, final=False):
        if final:
            self.log.error("no space left writing checkpoint.pt; previous checkpoint kept")
            return False
        return real(self, payload, final)
    monkeypatch.setattr(session_mod.Session, "save", save)
    sets = [a for k, v in {**TINY, "total_steps": 200, "algo": "ddpg"}.items()
            for a in ("--set", f"{k}={v}")]
    code = trainer_mod.main(["--quiet", "--out", str(tmp_path / "run"),
                             "--config", str(ROOT / "config/pendulum.yaml"), *sets])
    err = capsys.readouterr().err
    assert code == 1, err
    assert "final checkpoint NOT written after 1 episodes, 200 env steps" in err, err


def _start(out: Path, *extra: str) -> subprocess.Popen:
    sets = [a for k, v in {**TINY, "total_steps": 1600, "algo": "ddpg"}.items()
            for a in ("--set", f"{k}={v}")]
    return subprocess.Popen(
        [sys.executable, "-m", "gtmbmf_ros.core.trainer", "--quiet", "--out", str(out),
         "--config", str(ROOT / "config/pendulum.yaml"), *sets, *extra],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)


def _wait_rows(out: Path, n: int, p: subprocess.Popen, since: float,
               timeout: float = 300) -> None:
    """Until episodes.csv holds ``n`` rows and was written after ``since``: rows a killed run
    left behind do not count, so the signal reaches this process, not its interpreter start."""
    end, csv = time.monotonic() + timeout, out / "episodes.csv"
    while time.monotonic() < end:
        if csv.exists() and csv.stat().st_mtime >= since and len(read_csv(csv)) >= n:
            return
        assert p.poll() is None, p.communicate()[0]
        time.sleep(0.01)
    raise TimeoutError(f"{n} episodes")


def _into_next_episode(out: Path, n: int, p: subprocess.Popen, since: float,
                       rng: random.Random) -> None:
    """Wait for row ``n`` and row ``n + 1``, then sleep a random part of the time between
    them: the signal lands inside the episode after, on a fast CPU as on a slow one."""
    _wait_rows(out, n, p, since)
    t = time.monotonic()
    _wait_rows(out, n + 1, p, since)
    time.sleep(rng.uniform(0.0, 0.9) * (time.monotonic() - t))


def test_signals_at_random_points_then_resume_keeps_the_books(tmp_path):
    """SIGINT and SIGTERM: the step in progress ends, a final checkpoint of whole episodes,
    exit 128+signal, one line; SIGKILL: the last periodic checkpoint. Then resume to the end."""
    out, rng = tmp_path / "run", random.Random(7)
    plan = [(signal.SIGINT, 1), (signal.SIGKILL, 2), (signal.SIGTERM, 3)]
    for i, (sig, rows_before) in enumerate(plan):
        since = time.time()
        p = _start(out, *(["--resume"] if i else []))
        _into_next_episode(out, rows_before, p, since, rng)
        os.killpg(p.pid, sig)
        text = p.communicate(timeout=120)[0]
        assert "Traceback" not in text, text
        if sig == signal.SIGKILL:
            assert p.returncode == -signal.SIGKILL
            continue
        assert p.returncode == 128 + sig, text
        assert f"stopped by {sig.name}" in text and "--resume" in text, text
        ck = load_checkpoint(out / "checkpoint.pt")
        n = ck["agent"]["buffer"]["data"]["obs"].shape[0]
        assert n == sum(int(r["length"]) for r in read_csv(out / "episodes.csv"))
    p = _start(out)                                  # a previous run: refused, untouched
    text = p.communicate(timeout=120)[0]
    assert p.returncode == 2 and "refusing to start" in text and "Traceback" not in text
    assert len(text.strip().splitlines()) == 1, text
    p = _start(out, "--resume")
    text = p.communicate(timeout=600)[0]
    assert p.returncode == 0, text
    assert "done: 8 episodes, 1600 env steps" in text, text
    books(out, 1600)


def test_a_signal_while_the_run_directory_opens_is_a_clean_stop(tmp_path):
    """A resume trims episodes.csv to the checkpoint while the session opens; SIGTERM at that
    moment (here: sent from inside Session.__init__) stops the run the usual way, exit 143 and
    one line, instead of killing it halfway through."""
    sets = [f"--set={k}={v}" for k, v in {**TINY, "total_steps": 200, "algo": "ddpg"}.items()]
    script = (
        "import os, signal, sys\n"
        "from gtmbmf_ros.core import session, trainer\n"
        "real = session.Session.__init__\n"
        "def init(self, *a, **k):\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    real(self, *a, **k)\n"
        "session.Session.__init__ = init\n"
        "sys.exit(trainer.main(sys.argv[1:]))\n")
    p = subprocess.run([sys.executable, "-c", script, "--quiet", "--out", str(tmp_path / "run"),
                        "--config", str(ROOT / "config/pendulum.yaml"), *sets],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 128 + signal.SIGTERM, p.stdout + p.stderr
    assert "Traceback" not in p.stderr, p.stderr
    assert "stopped by SIGTERM after 0 episodes, 0 env steps" in p.stdout, p.stdout
    assert len(p.stdout.strip().splitlines()) == 1, p.stdout
