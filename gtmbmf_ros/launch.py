"""Plain-Python launcher: the sim, policy and learner nodes as separate processes.

    python -m gtmbmf_ros.launch [--params-file config/pendulum.yaml] [record:=true]
                                [--set total_steps=4000 ...] [--out runs/ros_pendulum]

ros2 launch has no wheels on pip-only machines, so this does what ``launch/train.launch.py``
does for ROS users: one params file for every node, signals forwarded (Ctrl-C stops the
graph cleanly, the learner writes its final checkpoint), the run ends when the learner has
done ``total_steps``.  Discovery stays on this machine unless ROS_AUTOMATIC_DISCOVERY_RANGE
says otherwise.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml

from ._paths import share_dir

NODES = ("learner", "policy", "sim")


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


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params-file", type=Path, default=None,
                    help="ROS params file (default: the packaged config/pendulum.yaml)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter for every node, e.g. --set total_steps=4000")
    ap.add_argument("--out", help="run directory (sets out_dir)")
    ap.add_argument("--record-dir", help="bag folder when record:=true (default OUT/bags)")
    ap.add_argument("launch_args", nargs="*", metavar="NAME:=VALUE",
                    help="launch arguments as in ros2 launch: record:=true")
    args = ap.parse_args(argv)
    args.record = False
    for item in args.launch_args:
        name, sep, value = item.partition(":=")
        if not sep or name != "record":
            ap.error(f"unknown launch argument {item!r} (known: record:=true|false)")
        args.record = value.lower() in ("1", "true", "yes", "on")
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
    print(f"[launch] params {params_file}, run directory {out}, "
          f"discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}", flush=True)
    if args.record:   # first, and the sim waits for it: bags start at the first step
        rec = {"record_dir": str(args.record_dir or out / "bags")}
        graph.start("recorder", node_command("recorder", params_file, rec), env)
        overrides["wait_for_recorder"] = True
    for node in NODES:
        graph.start(node, node_command(node, params_file, overrides), env)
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
