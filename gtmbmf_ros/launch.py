"""Plain-Python launcher: the sim, policy and learner nodes as separate processes.

    python -m gtmbmf_ros.launch [--params-file config/pendulum_sac.yaml] [record:=true]
                                [--pairs N | pairs:=N] [evaluator:=true]
                                [--set total_steps=4000 ...]
                                [--out runs/ros_pendulum] [--dry-run]

ros2 launch has no wheels on pip-only machines, so this does what ``launch/train.launch.py``
does for ROS users: one params file for every node, signals forwarded (Ctrl-C, SIGTERM or a
closed terminal stop the graph cleanly, the learner writes its final checkpoint), the run
ends when the learner has done ``total_steps`` (with N pairs: when every pair has done its own
``total_steps``), and then every node it started stops. Its nodes never outlive it: each one
gets the launcher's death as SIGTERM (``PR_SET_PDEATHSIG``), even after a SIGKILL. A node
started on its own (``ros2 run``, ``python -m gtmbmf_ros.nodes.sim``) keeps running, as ROS
nodes do. Discovery stays on this machine unless ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise.

Nothing starts on input it cannot use: the params file and every ``--set`` are validated
against the same specs as the in-process trainer (``core.params_file``); node-only settings
(``--set lockstep=false``) go to their node only; anything else is refused with one line
naming the key and the reason, exit status 2.

A real-time sim (``lockstep: false``, a robot that does not wait) implies a decoupled learner
(``decoupled: true``, docs/realtime.md): unless ``decoupled`` is set (params file or
``--set``), the learner gets it, and a note says so; set to false next to a real-time sim, it
is kept, with a one-line warning (that learner falls behind the robot).

``--pairs N`` (N >= 2) starts N sim+policy pairs in namespaces /env0 .. /env{N-1} and one
learner (root namespace) with ``sources: [/env0, ...]``.  Pair i runs with sim
``seed = seed + i * SEED_STRIDE`` (its training episodes reset with ``seed_i + n``, so no two
pairs start an episode from the same state) and ``policy_seed = policy_seed + i`` (its own
exploration noise); each sim's ``/clock`` is remapped to ``/env{i}/clock`` (N simulations
have N sim times), and record:=true starts one recorder per pair, in the pair's namespace,
writing ``<record-dir>/env{i}/<run_id>/``.  ``--pairs 1`` (the default) is the classic
single-pair graph in the root namespace.  See docs/scale_out.md.
"""
from __future__ import annotations

import argparse
import ctypes
import os
import shlex
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ._paths import share_dir
from .core.config import ROS_SHARED, spec_by_name
from .core.node_params import NODES, node_only_owners, node_param
from .core.params_file import (BUILTIN, block_node, check_setting, check_start,
                                read_params_file)
from .core.run_dir import SessionError, check_run_dir
from .core.spec import ConfigError

NODE_NAMES = ("learner", "policy", "sim")
SEED_STRIDE = 10_000        # pair i: sim seed + i * SEED_STRIDE (disjoint reset seeds)
MAX_PAIRS = 100             # so training seeds (< seed + 100 * 10_000) stay clear of the
#                             eval seeds (seed_i + core.episodes.EVAL_SEED_OFFSET = 1e6)
POLICY_SEED_DEFAULT = node_param("policy", "policy_seed").default
EXIT_REFUSED = 2            # as the trainer: the input was refused, nothing started
OUTPUTS = ("episodes.csv", "evals.csv", "curve.png", "checkpoint.pt")
# The main job's params file (`make run`, and the default here and in launch/train.launch.py):
# the pendulum config that holds -200 once it reaches it (docs/results.md "Session 28", 18
# seeds). config/pendulum.yaml, the paper's learner, can fall back below -200 after reaching it.
MAIN_PARAMS_FILE = "pendulum_sac.yaml"
PR_SET_PDEATHSIG = 1        # linux/prctl.h


class LaunchError(ConfigError):
    """Input the launcher refuses: printed as one line, exit status 2."""


def ros_value(value) -> str:
    if isinstance(value, tuple):
        value = list(value)
    return yaml.safe_dump(value, default_flow_style=True, width=10**6).strip() \
        .removesuffix("...").strip()


def node_command(node: str, params_file: Path, overrides: dict, namespace: str = "",
                 extra: list[str] | None = None) -> list[str]:
    cmd = [sys.executable, "-m", f"gtmbmf_ros.nodes.{node}", "--ros-args",
           "--params-file", str(params_file)]
    for name, value in overrides.items():
        cmd += ["-p", f"{name}:={ros_value(value)}"]
    if namespace:
        cmd += ["-r", f"__ns:={namespace}"]
    return cmd + (extra or [])


def for_node(node: str, values: dict) -> dict:
    """The settings among ``values`` that ``node`` has: the config fields it declares and
    its node-only parameters (ROS ignores the others, so they are not passed)."""
    spec, fields = NODES[node], spec_by_name()
    return {k: v for k, v in values.items()
            if (k in fields and spec.reads(k)) or k in spec.own() or k in BUILTIN}


# -- N pairs ---------------------------------------------------------------------------------
def pair_namespaces(pairs: int) -> list[str]:
    """'' (root) for one pair, else /env0 .. /env{pairs-1}."""
    if not 1 <= pairs <= MAX_PAIRS:
        raise ValueError(f"pairs must be in 1..{MAX_PAIRS}, got {pairs}")
    return [""] if pairs == 1 else [f"/env{i}" for i in range(pairs)]


def node_block(doc: dict, node: str) -> dict:
    """The params file's node-only block (``/sim:`` or ``sim:``).

    A ``/sim`` key only matches the node /sim, not /env0/sim, so for namespaced nodes the
    launcher passes these values explicitly (``-p``) and the file keeps working unchanged.
    """
    for key in (f"/{node}", node):
        block = (doc or {}).get(key)
        if isinstance(block, dict):
            return dict(block.get("ros__parameters") or {})
    return {}


def pair_seeds(doc: dict, overrides: dict, index: int) -> dict[str, dict]:
    """Per-pair seed parameters: {'sim': {'seed': ..}, 'policy': {'policy_seed': ..}}."""
    shared = ((doc or {}).get("/**") or {}).get("ros__parameters") or {}
    sim = {**shared, **node_block(doc, "sim"), **overrides}
    pol = {**shared, **node_block(doc, "policy"), **overrides}
    return {"sim": {"seed": int(sim.get("seed", 0)) + index * SEED_STRIDE},
            "policy": {"policy_seed": int(pol.get("policy_seed", POLICY_SEED_DEFAULT)) + index}}


def settings_of(doc: dict, node: str, name: str) -> list[tuple[str, Any]]:
    """(block key, value) of every block of the params file that sets ``name`` for a node
    named ``node`` (``/**``, ``/sim``, ``sim``, ``/env0/sim``), in file order."""
    out = []
    for key, block in (doc or {}).items():
        values = block.get("ros__parameters") if isinstance(block, dict) else None
        if isinstance(values, dict) and name in values and \
                (key == ROS_SHARED or block_node(key) == node):
            out.append((str(key), values[name]))
    return out


def realtime_learner(doc: dict, overrides: dict,
                     source: str = "the params file") -> tuple[dict, str | None]:
    """A real-time sim implies a decoupled learner: (what the learner gets on top of the
    params file, the line to show the user or None).

    Real time: a sim's ``lockstep`` is false (``--set``, or any block reaching a sim). A
    lockstep learner trains one transition at a time as they come and falls behind a robot
    that does not wait (its inbox grows, and drops at inbox_size): unless ``decoupled`` is
    set, the learner gets ``decoupled: true``; set to false, it is kept and warned about."""
    if "lockstep" in overrides:
        realtime = overrides["lockstep"] is False
    else:
        realtime = any(v is False for _, v in settings_of(doc, "sim", "lockstep"))
    if not realtime:
        return {}, None
    if "decoupled" in overrides:
        value = overrides["decoupled"]
        where = f"--set decoupled={ros_value(value)}"
    else:
        found = settings_of(doc, "learner", "decoupled")
        if not found:
            return {"decoupled": True}, (
                "the sim runs in real time (lockstep: false): the learner runs decoupled "
                "(decoupled:=true; set decoupled to choose)")
        key, value = found[-1]
        where = f"decoupled: {ros_value(value)} under {key} in {source}"
    if value is False:
        return {}, ("warning: the sim runs in real time (lockstep: false) but the learner "
                    f"is not decoupled ({where}): it trains one transition at a time as "
                    "they arrive, falls behind the robot and drops transitions at "
                    "inbox_size (docs/realtime.md)")
    return {}, None


def plan_graph(params_file: Path, overrides: dict, pairs: int = 1, record: bool = False,
               record_dir: Path | None = None,
               evaluator: bool = False) -> list[tuple[str, list[str]]]:
    """(label, command) of every process of one run, in start order (recorders first).
    Each node gets the overrides it has (``for_node``).

    ``evaluator``: also the off-robot evaluator (nodes/evaluator.py), before the sims so it
    counts the robot's transitions from the first; with N pairs it follows pair /env0."""
    doc = yaml.safe_load(Path(params_file).read_text()) or {}
    namespaces = pair_namespaces(pairs)
    overrides = dict(overrides)
    if record:
        overrides["wait_for_recorder"] = True   # the sims wait: bags start at the first step
    out: list[tuple[str, list[str]]] = []
    if record:
        base = Path(record_dir or Path(overrides.get("out_dir", "runs/ros")) / "bags")
        for ns in namespaces:
            rec = {**for_node("recorder", overrides),
                   "record_dir": str(base / ns.strip("/") if ns else base)}
            extra = (["-r", f"/clock:={ns}/clock", "-r", "learner_status:=/learner_status"]
                     if ns else [])
            out.append((f"recorder{ns}", node_command("recorder", params_file, rec, ns, extra)))
    learner = {**for_node("learner", overrides), **realtime_learner(doc, overrides)[0]}
    if pairs > 1:
        learner["sources"] = namespaces
    out.append(("learner", node_command("learner", params_file, learner)))
    if evaluator:
        ns = namespaces[0]
        values = for_node("evaluator", {**(node_block(doc, "evaluator") if ns else {}),
                                         **overrides})
        extra = ["-r", "learner_status:=/learner_status"] if ns else []
        out.append((f"evaluator{ns}", node_command("evaluator", params_file, values, ns,
                                                   extra)))
    for i, ns in enumerate(namespaces):
        seeds = pair_seeds(doc, overrides, i) if ns else {"sim": {}, "policy": {}}
        for node in ("policy", "sim"):
            values = for_node(node, {**(node_block(doc, node) if ns else {}), **overrides,
                                     **seeds[node]})
            extra = ["-r", f"/clock:={ns}/clock"] if ns and node == "sim" else []
            out.append((f"{node}{ns}", node_command(node, params_file, values, ns, extra)))
    return out


# -- validation ------------------------------------------------------------------------------
def parse_sets(items: list[str]) -> dict[str, Any]:
    """``--set NAME=VALUE`` pairs (values read as YAML: 3, 1e-3, true, [64, 64]), each checked
    against its spec and converted to the parameter's type."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise LaunchError(f"--set {item}: expected NAME=VALUE")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            raise LaunchError(f"--set {item}: {name}: {text!r} is not a value") from None
        reason = check_setting(name, value)
        if reason:
            raise LaunchError(f"--set {item}: {reason}")
        spec = spec_by_name().get(name) or BUILTIN.get(name) or \
            node_param(node_only_owners(name)[0], name)
        out[name] = spec.coerce(value)       # e.g. 1 -> 1.0 for a float: ROS is strict
    return out


def check_routes(overrides: dict, record: bool) -> None:
    """Every node-only setting must reach a node this run starts."""
    started = set(NODE_NAMES) | ({"recorder"} if record else set())
    for name in overrides:
        owners = node_only_owners(name)
        if owners and not started & set(owners):
            raise LaunchError(f"--set {name}: a {' and '.join(owners)} setting, but this run "
                              f"starts no {owners[0]} (record:=true starts the recorder)")


def check_out(path: Path, what: str = "--out") -> None:
    """Make sure ``path`` is (or can be made) a writable folder; if not, refuse and leave
    nothing behind."""
    if path.exists() and not path.is_dir():
        raise LaunchError(f"{what} {path}: exists and is not a directory")
    made = []
    try:
        missing = [p for p in [path, *path.parents] if not p.exists()]
        for p in reversed(missing):
            p.mkdir()
            made.append(p)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        for p in reversed(made):
            p.rmdir()
        raise LaunchError(f"{what} {path}: not writable ({exc.strerror or exc})") from None


@dataclass
class Run:
    """A validated launch: what to start and where its outputs go."""

    params_file: Path
    overrides: dict
    out: Path
    plan: list[tuple[str, list[str]]]
    notes: tuple[str, ...] = ()     # lines for the user (stderr), e.g. the decoupled learner


def prepare(args: argparse.Namespace) -> Run:
    """Validate everything the run needs, in the order a user fixes it; LaunchError first
    problem. Only the last step (the run directory) may create anything."""
    params_file = args.params_file or share_dir("config") / MAIN_PARAMS_FILE
    params = read_params_file(params_file)
    overrides = parse_sets(args.set)
    check_routes(overrides, args.record)
    cfg = params.learner_config()      # what the learner will run with
    for name, value in overrides.items():
        if name in spec_by_name():
            cfg.set_flat(name, value)
    reason = check_start(cfg, overrides.get("stage", params.learner_stage()))
    if reason:
        raise LaunchError(reason)
    out = Path(args.out or cfg.trainer.out_dir)
    overrides["out_dir"] = str(out)
    record_dir = Path(args.record_dir) if args.record_dir else out / "bags"
    if not args.dry_run:        # the commands may be meant for other hosts
        check_out(out)
        try:    # the learner would refuse it, after sim and policy had started
            check_run_dir(out, cfg.trainer.resume, cfg.trainer.overwrite)
        except SessionError as exc:
            raise LaunchError(str(exc)) from None
        if args.record:
            check_out(record_dir, "--record-dir")
    elif out.exists() and not out.is_dir():
        raise LaunchError(f"--out {out}: exists and is not a directory")
    plan = plan_graph(params_file, overrides, args.pairs, args.record, record_dir,
                      args.evaluator)
    doc = yaml.safe_load(Path(params_file).read_text()) or {}
    note = realtime_learner(doc, overrides, str(params_file))[1]
    return Run(Path(params_file), overrides, out, plan, (note,) if note else ())


# -- running ---------------------------------------------------------------------------------
def say(text: str) -> None:
    """Print, and go on if stdout is gone (the terminal closed: SIGHUP)."""
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except (OSError, ValueError):
        pass


def _pump(name: str, stream) -> None:
    """Forward a node's output; keep draining it even when stdout is gone, so a node never
    blocks on a full pipe."""
    for line in iter(stream.readline, b""):
        say(f"[{name}] {line.decode(errors='replace')}")


def _die_with_parent(parent: int):
    """A ``preexec_fn``: the child gets SIGTERM when the launcher dies, however it dies
    (SIGKILL included), and stops cleanly (run_node treats SIGTERM like Ctrl-C)."""
    libc = ctypes.CDLL(None, use_errno=True)

    def preexec() -> None:
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent:        # the launcher died before prctl took effect
            os.kill(os.getpid(), signal.SIGTERM)
    return preexec


class Graph:
    """Child processes of one run; stops them all when any of them exits."""

    def __init__(self) -> None:
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, plan: list[tuple[str, list[str]]], env: dict) -> None:
        """Start every process, then the output pumps: no thread runs while forking, so the
        ``preexec_fn`` is safe."""
        preexec = _die_with_parent(os.getpid())
        for name, cmd in plan:
            self.procs[name] = subprocess.Popen(
                cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=preexec)
        for name, p in self.procs.items():
            say(f"[launch] started {name} (pid {p.pid})\n")
            threading.Thread(target=_pump, args=(name, p.stdout), daemon=True).start()

    def stop(self, grace: float = 15.0) -> None:
        """SIGTERM to every node: a running node stops cleanly (run_node handles it as
        Ctrl-C; the learner writes its final checkpoint); one still importing its modules
        just ends, where SIGINT would print a KeyboardInterrupt traceback."""
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace
        for p in self.procs.values():
            try:
                p.wait(timeout=max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def wait(self, main: str, signals: list[int]) -> tuple[str, int] | None:
        """Block until ``main`` exits, any other node exits (a sim or policy never ends by
        itself, so that is a failure), or a signal lands in ``signals``: (name, exit code) of
        the node that ended, None on a signal."""
        while not signals:
            for name, p in self.procs.items():
                code = p.poll()
                if code is None:
                    continue
                if name != main:
                    say(f"[launch] {name} exited with {code}; stopping the graph\n")
                return name, code
            time.sleep(0.2)
        say(f"[launch] signal {signals[0]}: stopping the graph\n")
        return None


def exit_status(ended: tuple[str, int] | None, main: str = "learner") -> tuple[int, str]:
    """The launcher's exit status and the closing line's account of how the run ended:
    ``main``'s status (128 + N if signal N killed it), 1 if another node ended the run,
    130 if a signal stopped the launcher."""
    if ended is None:
        return 130, "stopped by a signal"
    name, code = ended
    if name != main:
        return 1, f"{name} exited with {code}"
    return (128 - code if code < 0 else code), f"{main} exit code {code}"


def _truthy(value: str) -> bool:
    return value.lower() in ("1", "true", "yes", "on")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):   # one line, no usage block
        self.exit(EXIT_REFUSED, f"{self.prog}: {message} (see --help)\n")


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = _Parser(prog="gtmbmf_ros.launch", description=__doc__.split("\n")[0])
    ap.add_argument("--params-file", type=Path, default=None,
                    help=f"ROS params file (default: the packaged config/{MAIN_PARAMS_FILE})")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter, e.g. --set total_steps=4000; node-only "
                    "settings (--set lockstep=false) go to their node")
    ap.add_argument("--out", help="run directory (sets out_dir)")
    ap.add_argument("--record-dir", help="bag folder when record:=true (default OUT/bags; "
                    "with N pairs, one subfolder env<i> per pair)")
    ap.add_argument("--pairs", type=int, default=None, metavar="N",
                    help=f"sim+policy pairs in /env0../env<N-1>, one learner (1..{MAX_PAIRS}, "
                    "default 1: the single pair in the root namespace)")
    ap.add_argument("--dry-run", action="store_true",
                    help="print the node commands (one per line) and exit, e.g. to run the "
                    "pairs on other hosts")
    ap.add_argument("launch_args", nargs="*", metavar="NAME:=VALUE",
                    help="launch arguments as in ros2 launch: record:=true pairs:=4 "
                    "evaluator:=true (the off-robot evaluator node, docs/realtime.md)")
    args = ap.parse_args(argv)
    args.record = args.evaluator = False
    pairs = None
    for item in args.launch_args:
        name, sep, value = item.partition(":=")
        if sep and name == "record":
            if value.lower() not in ("1", "true", "yes", "on", "0", "false", "no", "off"):
                ap.error(f"record:= expects true or false, got {value!r}")
            args.record = _truthy(value)
        elif sep and name == "evaluator":
            args.evaluator = _truthy(value)
        elif sep and name == "pairs":
            try:
                pairs = int(value)
            except ValueError:
                ap.error(f"pairs:= expects an integer, got {value!r}")
        else:
            ap.error(f"unknown launch argument {item!r} "
                     "(known: record:=true|false, pairs:=N, evaluator:=true|false)")
    if pairs is not None and args.pairs is not None and pairs != args.pairs:
        ap.error(f"--pairs {args.pairs} and pairs:={pairs} disagree")
    args.pairs = pairs if pairs is not None else (args.pairs or 1)
    if not 1 <= args.pairs <= MAX_PAIRS:
        ap.error(f"pairs must be in 1..{MAX_PAIRS} (training and evaluation reset seeds "
                 f"of the pairs stay disjoint up to there), got {args.pairs}")
    return args


def outputs_line(out: Path, how: str) -> str:
    """The closing line: how the run ended, and only the outputs that exist."""
    found = [name for name in OUTPUTS if (out / name).is_file()]
    what = f"outputs in {out}/: {', '.join(found)}" if found else f"no outputs in {out}/"
    return f"[launch] done ({how}); {what}\n"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        run = prepare(args)
    except ConfigError as exc:
        print(f"gtmbmf_ros.launch: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    for note in run.notes:      # stderr: --dry-run's stdout stays the commands
        print(f"gtmbmf_ros.launch: {note}", file=sys.stderr, flush=True)
    if args.dry_run:
        for name, cmd in run.plan:
            print(f"# {name}\n{shlex.join(cmd)}")
        return 0
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("PYTHONUNBUFFERED", "1")
    # The handler only appends (atomic, no lock): one that printed or set an Event could
    # deadlock or raise a reentrant-write error when a second signal interrupted the first
    # (Ctrl-C under a shell's job control and a kill a moment later).
    signals: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, lambda signum, _frame: signals.append(signum))
    pairs = f", {args.pairs} sim+policy pairs" if args.pairs > 1 else ""
    say(f"[launch] params {run.params_file}, run directory {run.out}, "
        f"discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}{pairs}\n")
    graph = Graph()
    graph.start(run.plan, env)
    ended = graph.wait("learner", signals)
    graph.stop()
    code, how = exit_status(ended)
    say(outputs_line(run.out, how))
    return code


if __name__ == "__main__":
    sys.exit(main())
