"""The ROS user's front door over real rclpy (loopback-only namespace): the plain launcher's
single-pair run, its nodes never outliving it, a complete ``ros2 param dump`` on every node,
status stamps and names, one-line config errors at node start."""
from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path

import pytest

import graph
from probe import Probe
from rosnet import wait_until

from gtmbmf_ros import launch
from gtmbmf_ros.core.results import read_csv

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[1]
# the learner's cost pinned here (what the shipped file says is being tuned)
LIGHT = {**graph.FAST, "updates_per_step": 1, "num_samples": 8, "eval_every": 2}


def _sets(values: dict) -> list[str]:
    out = []
    for k, v in values.items():
        out += ["--set", f"{k}={launch.ros_value(v)}"]
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state != "Z"


def _started(text: str) -> dict[str, int]:
    return {m.group(1): int(m.group(2))
            for m in re.finditer(r"^\[launch\] started (\S+) \(pid (\d+)\)$", text, re.M)}


def _start_launcher(ros_env, out: Path, **values):
    proc = ros_env.spawn_node("gtmbmf_ros.launch", ["--out", out, *_sets({**LIGHT, **values})])
    text = ros_env.wait_output(proc, "[launch] started sim (pid", 60)
    ros_env.wait_output(proc, "learner ready", 120)
    return proc, _started(ros_env.output(proc) or text)


def _all_gone(pids, timeout: float, ros_env) -> None:
    wait_until(lambda: not any(_alive(p) for p in pids), timeout,
               msg=lambda: f"nodes still running: {[p for p in pids if _alive(p)]}\n"
               + ros_env.all_output())


def test_single_pair_run_ends_and_its_nodes_stop(ros_env, tmp_path):
    """The `make run` path (packaged params file, one pair) with a short budget."""
    out = tmp_path / "run"
    proc = ros_env.spawn_node("gtmbmf_ros.launch",
                              ["--out", out, *_sets({**LIGHT, "total_steps": 400})])
    assert proc.wait(300) == 0, ros_env.all_output()
    text = ros_env.output(proc)
    pids = _started(text)
    assert set(pids) == {"learner", "policy", "sim"}, text
    _all_gone(pids.values(), 10, ros_env)      # sim and policy stopped with the run
    rows = read_csv(out / "episodes.csv")
    assert [int(r["env_steps"]) for r in rows] == [200, 400]
    assert len(read_csv(out / "evals.csv")) == 2
    assert text.rstrip().endswith(f"[launch] done (learner exit code 0); outputs in {out}/: "
                                  "episodes.csv, evals.csv, curve.png, checkpoint.pt"), text


def test_a_dying_sim_stops_the_graph(ros_env, tmp_path):
    out = tmp_path / "run"
    proc, pids = _start_launcher(ros_env, out, total_steps=100_000)
    os.kill(pids["sim"], signal.SIGKILL)
    assert proc.wait(60) == 1, ros_env.all_output()
    text = ros_env.output(proc)
    assert f"[launch] sim exited with {-signal.SIGKILL}; stopping the graph" in text
    _all_gone(pids.values(), 10, ros_env)
    assert "[launch] done (sim exited with -9); outputs in" in text


def test_sighup_stops_the_graph_like_sigint(ros_env, tmp_path):
    out = tmp_path / "run"
    proc, pids = _start_launcher(ros_env, out, total_steps=100_000)
    proc.send_signal(signal.SIGHUP)                     # the terminal was closed
    assert proc.wait(60) == 130, ros_env.all_output()
    _all_gone(pids.values(), 10, ros_env)
    assert (out / "checkpoint.pt").is_file()             # the learner closed cleanly
    assert f"signal {int(signal.SIGHUP)}: stopping the graph" in ros_env.output(proc)


def test_a_signal_while_the_nodes_start_is_quiet(ros_env, tmp_path):
    """Ctrl-C (or a closed terminal) a moment after the start, while the nodes still import
    torch and rclpy: they stop without a KeyboardInterrupt traceback, none is left."""
    out = tmp_path / "run"
    proc = ros_env.spawn_node("gtmbmf_ros.launch", ["--out", out, *_sets(LIGHT)])
    ros_env.wait_output(proc, "[launch] started sim (pid", 60)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(60) == 130, ros_env.all_output()
    text = ros_env.output(proc)
    _all_gone(_started(text).values(), 10, ros_env)
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text


def test_sigkill_of_the_launcher_takes_its_nodes(ros_env, tmp_path):
    out = tmp_path / "run"
    proc, pids = _start_launcher(ros_env, out, total_steps=100_000)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    _all_gone(pids.values(), 30, ros_env)               # SIGTERM through PR_SET_PDEATHSIG
    assert (out / "checkpoint.pt").is_file()             # ... so the learner still saved


def test_a_node_started_alone_keeps_running_after_its_run(ros_env, tmp_path):
    """Started by a parent that exits at once, with no launcher: it outlives its parent and
    its own run (real time, no learner: wait_for_learner off), as ROS nodes do."""
    log = tmp_path / "sim.log"
    starter = ros_env.spawn_code(
        "import subprocess, sys\n"
        "p = subprocess.Popen([sys.executable, '-m', 'gtmbmf_ros.nodes.sim', '--ros-args', "
        f"'--params-file', {str(graph.PARAMS)!r}, '-p', 'lockstep:=false', "
        "'-p', 'control_rate:=200.0', '-p', 'total_steps:=40', '-p', 'eval_every:=0', "
        "'-p', 'wait_for_learner:=false'], "
        f"stdout=open({str(log)!r}, 'wb'), stderr=subprocess.STDOUT)\n"
        "print('STARTED', p.pid, flush=True)\n", name="starter")
    assert starter.wait(30) == 0, ros_env.all_output()
    pid = int(re.search(r"STARTED (\d+)", ros_env.output(starter)).group(1))
    try:
        wait_until(lambda: "run complete" in log.read_text() or not _alive(pid), 90,
                   msg=lambda: log.read_text())
        time.sleep(2.0)
        assert _alive(pid), log.read_text()
        assert "run complete: 40 training steps" in log.read_text()
    finally:
        if _alive(pid):
            os.kill(pid, signal.SIGINT)
            wait_until(lambda: not _alive(pid), 20, msg="the sim to stop on SIGINT")


def _param_client_calls(probe, node: str):
    from rcl_interfaces.msg import Parameter, ParameterType
    from rcl_interfaces.srv import (DescribeParameters, GetParameters, ListParameters,
                                    SetParameters)
    names = probe.call(ListParameters, f"{node}/list_parameters",
                       ListParameters.Request()).result.names
    values = probe.call(GetParameters, f"{node}/get_parameters",
                        GetParameters.Request(names=list(names))).values
    described = probe.call(DescribeParameters, f"{node}/describe_parameters",
                           DescribeParameters.Request(names=list(names))).descriptors
    return names, values, described, Parameter, ParameterType, SetParameters


@pytest.mark.parametrize("nodes", [("learner", "policy", "sim")])
def test_param_dump_then_reload_on_every_node(ros_env, tmp_path, nodes):
    """What `ros2 param dump` does: list, then get every parameter in ONE request (rclpy
    answers nothing if one has no value); then set the dumped values back (read-only ones
    left out), as `ros2 param load` of the dump does: nothing refused."""
    # the sim waits for a recorder on its topics, and this one records elsewhere: no training
    graph.start(ros_env, tmp_path, nodes=nodes, total_steps=100_000, wait_for_recorder=True)
    ros_env.spawn_node("gtmbmf_ros.nodes.recorder",
                       ["--ros-args", "-p", f"record_dir:={tmp_path / 'bags'}",
                        "-r", "__ns:=/elsewhere"])
    ros_env.spawn_node("gtmbmf_ros.nodes.evaluator", graph.ros_args(
        {"out_dir": str(tmp_path / "evaluator")}))
    probe = Probe(ros_env.domain_id)
    try:
        for node in ("/learner", "/policy", "/sim", "/elsewhere/recorder", "/evaluator"):
            names, values, described, Parameter, PT, SetParameters = \
                wait_until(lambda: _try(_param_client_calls, probe, node), 120,
                           msg=lambda: ros_env.all_output())
            assert len(names) > 3 and len(values) == len(names), (node, len(values))
            unset = [n for n, v in zip(names, values) if v.type == PT.PARAMETER_NOT_SET]
            assert not unset, (node, unset)
            writable = [Parameter(name=n, value=v) for n, v, d in
                        zip(names, values, described) if not d.read_only]
            assert writable, node
            results = probe.call(SetParameters, f"{node}/set_parameters",
                                 SetParameters.Request(parameters=writable)).results
            refused = [(p.name, r.reason) for p, r in zip(writable, results) if not r.successful]
            assert not refused, (node, refused)
            if node == "/learner":
                assert "prefill_bags" in names and "stage" in names
    finally:
        probe.close()


def _try(fn, *args):
    try:
        return fn(*args)
    except TimeoutError:
        return None


def test_status_is_stamped_and_named_by_the_node(ros_env, tmp_path):
    probe = Probe(ros_env.domain_id)
    try:
        for key in ("sim_status", "policy_status", "learner_status", "evaluator_status"):
            probe.listen(key)
        args = graph.ros_args({"out_dir": str(tmp_path)})
        ros_env.spawn_node("gtmbmf_ros.nodes.sim",
                           [*args, "-p", "use_sim_time:=true", "-p", "wait_for_learner:=false"])
        ros_env.spawn_node("gtmbmf_ros.nodes.policy", [*args, "-p", "wait_for_weights:=false"])
        # the learner follows the sim's clock; the evaluator keeps wall time
        ros_env.spawn_node("gtmbmf_ros.nodes.learner", [
            *graph.ros_args({**graph.FAST, "out_dir": str(tmp_path / "learner")}),
            "-p", "use_sim_time:=true", "-r", "transition:=/nowhere"])
        ros_env.spawn_node("gtmbmf_ros.nodes.evaluator", graph.ros_args(
            {"out_dir": str(tmp_path / "evaluator")}))

        def stamped(key, enough=lambda m: True):
            msgs = [m for m in probe.messages(key) if m.header.stamp.sec or
                    m.header.stamp.nanosec]
            return msgs[-1] if msgs and enough(msgs[-1]) else None
        sim = wait_until(lambda: stamped("sim_status", lambda m: _value(m, "sim_steps") > 20),
                         90, msg=ros_env.all_output)
        pol = wait_until(lambda: stamped("policy_status", lambda m: _value(m, "actions") > 20),
                         90, msg=ros_env.all_output)
        lrn = wait_until(lambda: stamped("learner_status"), 120, msg=ros_env.all_output)
        evl = wait_until(lambda: stamped("evaluator_status"), 120, msg=ros_env.all_output)
    finally:
        probe.close()
    names = [m.status[0].name for m in (sim, pol, lrn, evl)]
    assert names == ["/sim", "/policy", "/learner", "/evaluator"], names
    for msg, clock in ((sim, "sim"), (pol, "wall"), (lrn, "sim"), (evl, "wall")):
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if clock == "sim":
            assert 0 < t < 3600, (msg.status[0].name, t)        # sim time (use_sim_time)
        else:
            assert abs(t - time.time()) < 120, (msg.status[0].name, t)     # wall time


def _value(msg, *keys) -> int:
    kv = {k.key: k.value for st in msg.status for k in st.values}
    return next(int(kv[k]) for k in keys if k in kv)


@pytest.mark.parametrize("args,reason", [
    (["-p", "seed:=ten"], "-p seed:=ten: seed: expected int, got str"),
    (["-r", "badremap"], "Couldn't parse remap rule"),             # rcl's own refusal
    (["-p", "eval_episodes:=0"], "eval_episodes:"),
    (["-p", "max_lag:=-1"], "max_lag:"),
    (["-p", "horizn:=3"], "-p horizn:=3: horizn: unknown parameter (did you mean horizon?)"),
    (["-p", "control_rate:=20"], "control_rate: 20 is an integer; ROS needs a float"),
    ("typo", "bad.yaml: /**: horizn: unknown parameter"),
    ("stage", "stage: 3 with horizon 10"),
    ("null-block", "/sim: ros__parameters has no value"),
])
def test_node_config_error_is_one_line(ros_env, tmp_path, args, reason):
    """A node started on its own refuses what the launcher refuses (-p and params file)."""
    bad = tmp_path / "bad.yaml"
    if args == "null-block":
        bad.write_text("/sim:\n  ros__parameters:\n")
    elif args == "typo":
        bad.write_text("/**:\n  ros__parameters:\n    horizn: 3\n")
    elif args == "stage":
        bad.write_text("/**:\n  ros__parameters:\n    horizon: 10\n/learner:\n"
                       "  ros__parameters:\n    stage: 3\n")
    if isinstance(args, str):
        args = ["--params-file", str(bad)]
    proc = ros_env.spawn_node("gtmbmf_ros.nodes.sim", ["--ros-args", *args])
    assert proc.wait(60) == 2, ros_env.all_output()
    text = ros_env.output(proc)
    ours = [line for line in text.splitlines() if line.startswith("sim: refusing to start:")]
    assert len(ours) == 1 and reason in ours[0], text
    assert "Traceback" not in text and len(text.strip().splitlines()) <= 2, text


EXECUTABLES = ("sim", "policy", "learner", "recorder", "evaluator")


@pytest.mark.parametrize("node", EXECUTABLES)
def test_node_help_and_stray_arguments(ros_env, tmp_path, node):
    """`ros2 run gtmbmf_ros learner --help` prints the usage and the node's parameters
    (it used to start training); an argument outside --ros-args (`learner --params-file f`,
    which rclpy ignores) is refused with one line instead of running on the defaults."""
    from gtmbmf_ros.core.node_params import NODES

    proc = ros_env.spawn_node(f"gtmbmf_ros.nodes.{node}", ["--help"])
    assert proc.wait(60) == 0, ros_env.output(proc)
    text = ros_env.output(proc)
    assert text.startswith(f"usage: ros2 run gtmbmf_ros {node} [--ros-args"), text
    for spec in NODES[node].params:
        assert f"\n  {spec.name} = " in text, (spec.name, text)
    out = tmp_path / "out"
    where = "record_dir" if node == "recorder" else "out_dir"
    proc = ros_env.spawn_node(f"gtmbmf_ros.nodes.{node}", [
        "--params-file", str(graph.PARAMS), "--ros-args", "-p", f"{where}:={out}"])
    assert proc.wait(60) == 2, ros_env.output(proc)
    lines = ros_env.output(proc).strip().splitlines()
    assert lines == [f"{node}: refusing to start: unexpected argument '--params-file' (ROS "
                     "arguments go after --ros-args, e.g. --ros-args --params-file FILE -p "
                     "NAME:=VALUE; --help lists the parameters)"], lines
    assert not out.exists()


def test_a_start_stage_moves_the_learners_schedule(ros_env, tmp_path):
    """`stage: 2` in the params file (or -p) is where the learner starts, not a value the
    schedule overwrites with 1; one it cannot start at is refused with one line."""
    fresh = ros_env.spawn_node("gtmbmf_ros.nodes.learner", graph.ros_args(
        {**graph.FAST, "out_dir": str(tmp_path / "s2"), "stage": 2, "horizon": 3}))
    ros_env.wait_output(fresh, "learner ready", 120)
    assert "stage 2, H 3" in ros_env.output(fresh), ros_env.output(fresh)
    probe = Probe(ros_env.domain_id)
    try:
        got = wait_until(lambda: _try(probe.get_params, "/learner", ["stage", "horizon"]),
                         60, msg=ros_env.all_output)
    finally:
        probe.close()
    assert got == {"stage": 2, "horizon": 3}, got
    bad = ros_env.spawn_node("gtmbmf_ros.nodes.learner", graph.ros_args(
        {**graph.FAST, "out_dir": str(tmp_path / "s3"), "stage": 3, "horizon": 3}))
    assert bad.wait(120) == 2, ros_env.output(bad)
    lines = ros_env.output(bad).strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        "learner: refusing to start: stage: 3 with horizon 3"), lines


def test_shipped_params_files_and_their_dumps_load_in_ros(ros_env, tmp_path):
    """rcl itself reads every config/*.yaml and its full dump (`--ros-args --params-file`),
    and a node declares every value in them without a refusal."""
    from gtmbmf_ros.core import docgen

    files = sorted((ROOT / "config").glob("*.yaml"))
    for f in list(files):
        dump = tmp_path / f"dump_{f.name}"
        dump.write_text(docgen.dump(f))
        files.append(dump)
    code = (
        "import sys, rclpy\n"
        "from rclpy.node import Node\n"
        "from gtmbmf_ros.core.config import Config\n"
        "from gtmbmf_ros.core.node_params import NODES\n"
        "from gtmbmf_ros.nodes.params import declare_config, declare_node_params\n"
        "for f in sys.argv[1:]:\n"
        "    rclpy.init(args=['x', '--ros-args', '--params-file', f])\n"
        "    for name, spec in NODES.items():\n"
        "        n = Node(name)\n"
        "        cfg = Config()\n"
        "        declare_config(n, cfg, spec.config)\n"
        "        declare_node_params(n, spec.params)\n"
        "        n.destroy_node()\n"
        "    rclpy.shutdown()\n"
        "    print('OK', f, flush=True)\n")
    proc = ros_env.spawn_code(code, [str(f) for f in files], name="load")
    assert proc.wait(120) == 0, ros_env.all_output()
    assert ros_env.output(proc).count("OK ") == len(files), ros_env.output(proc)


def test_declare_refuses_an_override_its_spec_refuses(ros_env):
    """The last line of defence (a value that reached the node another way, e.g. a
    parameter override in code): declare() turns rclpy's refusals into one-line
    ConfigErrors."""
    code = (
        "import rclpy\n"
        "from rclpy.node import Node\n"
        "from rclpy.parameter import Parameter\n"
        "from gtmbmf_ros.core.config import spec_by_name\n"
        "from gtmbmf_ros.core.spec import ConfigError\n"
        "from gtmbmf_ros.nodes.params import declare\n"
        "rclpy.init()\n"
        "for name, value in (('seed', 'ten'), ('eval_episodes', 0), ('actor_lr', 1)):\n"
        "    n = Node('x', parameter_overrides=[Parameter(name, value=value)])\n"
        "    try:\n"
        "        declare(n, spec_by_name()[name])\n"
        "    except ConfigError as exc:\n"
        "        assert '\\n' not in str(exc) and str(exc).startswith(name + ':'), exc\n"
        "        print('REFUSED', exc, flush=True)\n"
        "    n.destroy_node()\n"
        "rclpy.shutdown()\n")
    proc = ros_env.spawn_code(code, name="declare")
    assert proc.wait(60) == 0, ros_env.all_output()
    assert ros_env.output(proc).count("REFUSED ") == 3, ros_env.output(proc)
