"""Plain-Python launcher: the sim, policy and learner nodes as separate processes.

    python -m gtmbmf_ros.launch [--params-file config/pendulum.yaml] [record:=true]
                                [--pairs N | pairs:=N] [evaluator:=true]
                                [--set total_steps=4000 ...]
                                [--out runs/ros_pendulum] [--dry-run]

ros2 launch has no wheels on pip-only machines, so this does what ``launch/train.launch.py``
does for ROS users: one params file for every node, signals forwarded (Ctrl-C stops the
graph cleanly, the learner writes its final checkpoint), the run ends when the learner has
done ``total_steps`` (with N pairs: when every pair has done its own ``total_steps``).
Discovery stays on this machine unless ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise.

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
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml

from ._paths import share_dir

NODES = ("learner", "policy", "sim")
SEED_STRIDE = 10_000        # pair i: sim seed + i * SEED_STRIDE (disjoint reset seeds)
MAX_PAIRS = 100             # so training seeds (< seed + 100 * 10_000) stay clear of the
#                             eval seeds (seed_i + core.episodes.EVAL_SEED_OFFSET = 1e6)
POLICY_SEED_DEFAULT = 12345  # nodes/policy.py POLICY_PARAMS (this module never imports rclpy)


def ros_value(value) -> str:
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


def node_command(node: str, params_file: Path, overrides: dict, namespace: str = "",
                 extra: list[str] | None = None) -> list[str]:
    cmd = [sys.executable, "-m", f"gtmbmf_ros.nodes.{node}", "--ros-args",
           "--params-file", str(params_file)]
    for name, value in overrides.items():
        cmd += ["-p", f"{name}:={ros_value(value)}"]
    if namespace:
        cmd += ["-r", f"__ns:={namespace}"]
    return cmd + (extra or [])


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


def plan_graph(params_file: Path, overrides: dict, pairs: int = 1, record: bool = False,
               record_dir: Path | None = None,
               evaluator: bool = False) -> list[tuple[str, list[str]]]:
    """(label, command) of every process of one run, in start order (recorders first).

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
            rec = {"record_dir": str(base / ns.strip("/") if ns else base)}
            extra = (["-r", f"/clock:={ns}/clock", "-r", "learner_status:=/learner_status"]
                     if ns else [])
            out.append((f"recorder{ns}", node_command("recorder", params_file, rec, ns, extra)))
    learner = dict(overrides)
    if pairs > 1:
        learner["sources"] = namespaces
    out.append(("learner", node_command("learner", params_file, learner)))
    if evaluator:
        ns = namespaces[0]
        values = {**(node_block(doc, "evaluator") if ns else {}), **overrides}
        extra = ["-r", "learner_status:=/learner_status"] if ns else []
        out.append((f"evaluator{ns}", node_command("evaluator", params_file, values, ns,
                                                   extra)))
    for i, ns in enumerate(namespaces):
        seeds = pair_seeds(doc, overrides, i) if ns else {"sim": {}, "policy": {}}
        for node in ("policy", "sim"):
            values = {**(node_block(doc, node) if ns else {}), **overrides, **seeds[node]}
            extra = ["-r", f"/clock:={ns}/clock"] if ns and node == "sim" else []
            out.append((f"{node}{ns}", node_command(node, params_file, values, ns, extra)))
    return out


def _pump(name: str, stream) -> None:
    for line in iter(stream.readline, b""):
        sys.stdout.write(f"[{name}] {line.decode(errors='replace')}")
        sys.stdout.flush()


class Graph:
    """Child processes of one run; stops them all when one that matters exits."""

    def __init__(self) -> None:
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, cmd: list[str], env: dict) -> None:
        p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             start_new_session=True)
        threading.Thread(target=_pump, args=(name, p.stdout), daemon=True).start()
        self.procs[name] = p

    def stop(self, grace: float = 15.0) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + grace
        for p in self.procs.values():
            try:
                p.wait(timeout=max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def wait(self, main: str) -> int:
        """Block until ``main`` exits (or any node dies); return ``main``'s exit code."""
        while True:
            for name, p in self.procs.items():
                code = p.poll()
                if code is not None and (name == main or code != 0):
                    if name != main:
                        print(f"[launch] {name} exited with {code}; stopping the graph",
                              flush=True)
                    return code if name == main else (code or 1)
            time.sleep(0.2)


def _truthy(value: str) -> bool:
    return value.lower() in ("1", "true", "yes", "on")


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params-file", type=Path, default=None,
                    help="ROS params file (default: the packaged config/pendulum.yaml)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter for every node, e.g. --set total_steps=4000")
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


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    params_file = args.params_file or share_dir("config") / "pendulum.yaml"
    overrides = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--set expects NAME=VALUE, got {item!r}")
        overrides[name] = yaml.safe_load(value)
    shared = yaml.safe_load(params_file.read_text())["/**"]["ros__parameters"]
    out = Path(args.out or overrides.get("out_dir") or shared.get("out_dir", "runs/ros"))
    overrides["out_dir"] = str(out)
    plan = plan_graph(params_file, overrides, args.pairs, args.record,
                      Path(args.record_dir) if args.record_dir else out / "bags",
                      args.evaluator)
    if args.dry_run:
        for name, cmd in plan:
            print(f"# {name}\n{shlex.join(cmd)}")
        return 0
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("PYTHONUNBUFFERED", "1")
    graph = Graph()
    stop = threading.Event()

    def on_signal(signum, _frame):
        print(f"[launch] signal {signum}: stopping the graph", flush=True)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    pairs = f", {args.pairs} sim+policy pairs" if args.pairs > 1 else ""
    print(f"[launch] params {params_file}, run directory {out}, "
          f"discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}{pairs}", flush=True)
    for name, cmd in plan:
        graph.start(name, cmd, env)
    code = 0
    waiter = threading.Thread(target=lambda: setattr(graph, "code", graph.wait("learner")),
                              daemon=True)
    waiter.start()
    while waiter.is_alive() and not stop.is_set():
        waiter.join(0.2)
    code = getattr(graph, "code", 130 if stop.is_set() else 0)
    graph.stop()
    print(f"[launch] done (learner exit code {code}); outputs in {out}/ "
          "(episodes.csv, evals.csv, curve.png, checkpoint.pt)", flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
