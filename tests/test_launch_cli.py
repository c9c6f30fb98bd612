"""The plain launcher's front door, without ROS: strict validation, routing, --dry-run.

Nothing here starts a node: every case is refused before the graph (exit 2, one line naming
the key and the reason), runs with --dry-run, or calls ``launch.prepare`` directly.
"""
from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from gtmbmf_ros import launch

ROOT = Path(__file__).resolve().parents[1]
PENDULUM = ROOT / "config" / "pendulum.yaml"
MAIN_JOB = ROOT / "config" / launch.MAIN_PARAMS_FILE     # the default params file


def _launch(*argv, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "gtmbmf_ros.launch", *map(str, argv)],
                          capture_output=True, text=True, cwd=cwd, timeout=60)


def _params(tmp_path, shared=None, **blocks) -> Path:
    doc = yaml.safe_load(PENDULUM.read_text())
    doc["/**"]["ros__parameters"].update(shared or {})
    for node, values in blocks.items():
        doc[f"/{node}"] = {"ros__parameters": values}
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


REFUSED = [
    ("typo in the file", lambda t: ["--params-file", _params(t, {"horizn": 3})],
     "horizn: unknown parameter (did you mean horizon?)"),
    ("--set typo", lambda t: ["--set", "horizn=3"], "horizn: unknown parameter"),
    ("--set wrong type", lambda t: ["--set", "horizon=ten"], "horizon: expected int, got str"),
    ("--set empty", lambda t: ["--set", "horizon="], "horizon: empty value"),
    ("--set out of range", lambda t: ["--set", "horizon=51"], "horizon: 51 is above the max"),
    ("--set no =", lambda t: ["--set", "horizon"], "--set horizon: expected NAME=VALUE"),
    ("stage 3 with H 10", lambda t: ["--params-file", _params(t, {"stage": 3})],
     "stage: 3 with horizon 10: stage 3 (fine-tuning) runs at horizon 0"),
    ("stage 3 with the learner's own H 10", lambda t: ["--params-file", _params(
        t, {"horizon": 0}, learner={"stage": 3, "horizon": 10})], "stage: 3 with horizon 10"),
    ("--set stage 3 with the learner's own H 10", lambda t: [
        "--params-file", _params(t, learner={"horizon": 10}), "--set", "stage=3"],
     "stage: 3 with horizon 10"),
    ("--set stage 3", lambda t: ["--set", "stage=3"], "stage: 3 with horizon 10"),
    ("node setting, wrong node block", lambda t: ["--params-file",
                                                  _params(t, policy={"lockstep": False})],
     "/policy: lockstep: not a parameter of the policy node"),
    ("recorder setting without recorder", lambda t: ["--set", "stamp=receive"],
     "--set stamp: a recorder setting, but this run starts no recorder"),
    ("missing file", lambda t: ["--params-file", t / "nope.yaml"], "nope.yaml: no such file"),
    ("empty file", lambda t: ["--params-file", _empty(t)], "empty.yaml: empty params file"),
    ("pairs:=abc", lambda t: ["pairs:=abc"], "pairs:= expects an integer, got 'abc'"),
    ("pairs:=0", lambda t: ["pairs:=0"], "pairs must be in 1..100"),
    ("record:=maybe", lambda t: ["record:=maybe"], "record:= expects true or false"),
    ("--out is a file", lambda t: ["--out", PENDULUM], "exists and is not a directory"),
]


def _empty(tmp_path):
    (tmp_path / "empty.yaml").write_text("")
    return tmp_path / "empty.yaml"


@pytest.mark.parametrize("argv,reason", [(a, r) for _, a, r in REFUSED],
                         ids=[n for n, _, _ in REFUSED])
def test_refused_before_any_node_with_one_line(tmp_path, argv, reason):
    r = _launch("--dry-run", "--out", tmp_path / "run", *argv(tmp_path))
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stdout == "", r.stdout             # no command planned, nothing started
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and reason in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "run").exists()


def _args(*argv):
    return launch.parse_args([str(a) for a in argv])


def test_out_that_is_not_writable_is_refused_and_nothing_is_left(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for out, why in ((blocker / "run", "not writable"), (Path("/proc/gtmbmf_nope/run"),
                                                          "not writable"),
                     (blocker, "exists and is not a directory")):
        with pytest.raises(launch.LaunchError, match=f"--out {out}: {why}"):
            launch.prepare(_args("--out", out))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
    fresh = tmp_path / "a" / "b" / "run"
    run = launch.prepare(_args("--out", fresh))        # made, and writable
    assert fresh.is_dir() and run.out == fresh and list(fresh.iterdir()) == []


def test_set_values_are_routed_to_their_node(tmp_path):
    run = launch.prepare(_args("--out", tmp_path, "--set", "lockstep=false", "--set",
                               "explore=false", "--set", "weights_every=3", "--set", "seed=2",
                               "--set", "horizon=3", "--set", "actor_lr=1", "--dry-run"))
    plan = dict(run.plan)

    def params(node):
        cmd = plan[node]
        return {cmd[i + 1].split(":=")[0]: yaml.safe_load(cmd[i + 1].split(":=", 1)[1])
                for i, a in enumerate(cmd) if a == "-p"}
    assert params("sim") == {"lockstep": False, "seed": 2}
    assert params("policy") == {"explore": False}
    learner = params("learner")
    assert learner == {"weights_every": 3, "seed": 2, "horizon": 3, "actor_lr": 1.0,
                       "out_dir": str(tmp_path), "decoupled": True}     # the sim: real time
    assert "actor_lr:=1.0" in plan["learner"]      # ROS reads 1 as an integer: sent as 1.0


def test_dry_run_prints_the_commands_and_starts_nothing(tmp_path):
    out = tmp_path / "run"
    r = _launch("--dry-run", "--out", out, "--pairs", "2", "record:=true",
                "--set", "total_steps=400", "--set", "max_lag=2")
    assert r.returncode == 0, r.stderr
    blocks = r.stdout.strip().split("# ")[1:]
    names = [b.split("\n", 1)[0] for b in blocks]
    assert names == ["recorder/env0", "recorder/env1", "learner", "policy/env0", "sim/env0",
                     "policy/env1", "sim/env1"]
    cmds = {n: shlex.split(b.split("\n", 1)[1]) for n, b in zip(names, blocks)}
    for name, cmd in cmds.items():
        assert cmd[:3] == [sys.executable, "-m", f"gtmbmf_ros.nodes.{name.split('/')[0]}"]
        assert cmd[cmd.index("--params-file") + 1] == str(MAIN_JOB)
    assert "max_lag:=2" in cmds["sim/env1"] and "max_lag:=2" not in cmds["learner"]
    assert "total_steps:=400" in cmds["sim/env0"] and "total_steps:=400" in cmds["learner"]
    assert not out.exists()


def test_make_run_and_make_train_run_the_same_main_job():
    """`make run` is the launcher on its default params file, `make train` the trainer on the
    same file, and that file is a shipped config whose learner is SAC (the one that holds
    -200): a second source of the main job's file would drift."""
    make = (ROOT / "Makefile").read_text()
    run = make.split("\nrun: venv\n", 1)[1].split("\n\n", 1)[0].strip()
    train = make.split("\ntrain: venv\n", 1)[1].split("\n\n", 1)[0].strip()
    assert run == "$(PY) -m gtmbmf_ros.launch"
    assert train == f"$(PY) -m gtmbmf_ros.core.trainer --config config/{launch.MAIN_PARAMS_FILE}"
    doc = yaml.safe_load(MAIN_JOB.read_text())["/**"]["ros__parameters"]
    assert doc["learner"] == "sac" and doc["env_id"] == "gtmbmf/MujocoPendulum-v0"


def test_closing_line_lists_only_outputs_that_exist(tmp_path):
    assert launch.outputs_line(tmp_path, "learner exit code 1") == \
        f"[launch] done (learner exit code 1); no outputs in {tmp_path}/\n"
    (tmp_path / "episodes.csv").write_text("x")
    (tmp_path / "checkpoint.pt").write_text("x")
    assert launch.outputs_line(tmp_path, "learner exit code 0").endswith(
        f"outputs in {tmp_path}/: episodes.csv, checkpoint.pt\n")


def test_exit_status_says_which_node_ended_the_run():
    assert launch.exit_status(("learner", 0)) == (0, "learner exit code 0")
    assert launch.exit_status(("learner", -9)) == (137, "learner exit code -9")
    assert launch.exit_status(("sim", -9)) == (1, "sim exited with -9")
    assert launch.exit_status(("policy", 0)) == (1, "policy exited with 0")
    assert launch.exit_status(None) == (130, "stopped by a signal")


def _learner_params(cmd: list[str]) -> dict:
    return {cmd[i + 1].split(":=")[0]: yaml.safe_load(cmd[i + 1].split(":=", 1)[1])
            for i, a in enumerate(cmd) if a == "-p"}


def _dry_run_learner(tmp_path, *argv):
    r = _launch("--dry-run", "--out", tmp_path / "run", *argv)
    assert r.returncode == 0, r.stdout + r.stderr
    blocks = dict(b.split("\n", 1) for b in r.stdout.strip().split("# ")[1:])
    return _learner_params(shlex.split(blocks["learner"])), r.stderr.strip().splitlines()


REALTIME = [
    # (case, argv, learner's decoupled on the command line, the line on stderr or None)
    ("lockstep run: unchanged", lambda t: [], None, None),
    ("--set lockstep=false", lambda t: ["--set", "lockstep=false"], True,
     "the sim runs in real time (lockstep: false): the learner runs decoupled"),
    ("/sim block", lambda t: ["--params-file", _params(t, sim={"lockstep": False})], True,
     "the learner runs decoupled (decoupled:=true; set decoupled to choose)"),
    ("/sim block, 2 pairs", lambda t: ["--params-file", _params(t, sim={"lockstep": False}),
                                       "--pairs", "2"], True, "the learner runs decoupled"),
    ("--set lockstep=true beats the file", lambda t: [
        "--params-file", _params(t, sim={"lockstep": False}), "--set", "lockstep=true"],
     None, None),
    ("decoupled false by --set", lambda t: ["--set", "lockstep=false", "--set",
                                            "decoupled=false"], False,
     "warning: the sim runs in real time (lockstep: false) but the learner is not decoupled "
     "(--set decoupled=false)"),
    ("decoupled false in /learner", lambda t: ["--params-file", _params(
        t, sim={"lockstep": False}, learner={"decoupled": False})], None,
     "is not decoupled (decoupled: false under /learner in "),
    ("decoupled true in /learner", lambda t: ["--params-file", _params(
        t, sim={"lockstep": False}, learner={"decoupled": True})], None, None),
    ("the shipped real-time file", lambda t: ["--params-file",
                                              ROOT / "config" / "pendulum_realtime.yaml"],
     None, None),
]


@pytest.mark.parametrize("argv,decoupled,line", [c[1:] for c in REALTIME],
                         ids=[c[0] for c in REALTIME])
def test_a_realtime_sim_implies_a_decoupled_learner(tmp_path, argv, decoupled, line):
    learner, err = _dry_run_learner(tmp_path, *argv(tmp_path))
    assert learner.get("decoupled") == decoupled, learner
    if line is None:
        assert err == []
    else:
        assert len(err) == 1 and line in err[0] and err[0].startswith("gtmbmf_ros.launch: "), \
            err


def test_the_learners_own_block_counts_for_stage_and_horizon(tmp_path):
    """rcl gives the learner its /learner block over /**: H 0 there makes stage 3 fit."""
    r = _launch("--dry-run", "--out", tmp_path / "run", "--params-file",
                _params(tmp_path, learner={"stage": 3, "horizon": 0}))
    assert r.returncode == 0, r.stderr
    r = _launch("--dry-run", "--out", tmp_path / "run", "--params-file",
                _params(tmp_path, learner={"horizon": 0}), "--set", "stage=3")
    assert r.returncode == 0, r.stderr


class _Started(Exception):
    pass


def _main_until_a_node_starts(monkeypatch, capsys, *argv) -> tuple[int | None, str]:
    """launch.main up to the point where it would start the graph: (exit status, stderr)
    if it refused, (None, stderr) if it got as far as starting a node."""
    def start(self, plan, env):
        raise _Started
    monkeypatch.setattr(launch.Graph, "start", start)
    try:
        code = launch.main([str(a) for a in argv])
    except _Started:
        code = None
    return code, capsys.readouterr().err


def test_a_previous_run_is_refused_before_any_node_starts(tmp_path, monkeypatch, capsys):
    """The run-directory rule (README "Run directories") is the launcher's first word, not
    the learner's after sim and policy have started."""
    old, fresh = tmp_path / "old", tmp_path / "fresh"
    old.mkdir()
    (old / "checkpoint.pt").write_bytes(b"x")
    (old / "episodes.csv").write_text("episode,env_steps\n0,200\n")
    learner_resume = _params(tmp_path, learner={"resume": True})
    cases = [
        (["--out", old], f"{old} holds a previous run (checkpoint.pt, episodes.csv); set "
         "resume: true to continue it or overwrite: true"),
        (["--out", fresh, "--set", "resume=true"],
         f"resume: true but there is no {fresh}/checkpoint.pt to continue"),
        (["--out", fresh, "--params-file", learner_resume],       # the learner's own block
         f"resume: true but there is no {fresh}/checkpoint.pt to continue"),
        (["--out", old, "--set", "resume=true", "--set", "overwrite=true"],
         "resume and overwrite are both set"),
    ]
    for argv, reason in cases:
        code, err = _main_until_a_node_starts(monkeypatch, capsys, *argv)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and reason in lines[0], (argv, code, err)
    assert sorted(p.name for p in old.iterdir()) == ["checkpoint.pt", "episodes.csv"]
    for argv in (["--out", old, "--set", "resume=true"], ["--out", old, "--set",
                                                          "overwrite=true"],
                 ["--out", fresh]):
        code, err = _main_until_a_node_starts(monkeypatch, capsys, *argv)
        assert code is None, (argv, err)
    assert (old / "checkpoint.pt").read_bytes() == b"x"     # the learner replaces it, later
