"""The real-time robot graph for benches: learner, policy, evaluator and a real-time sim as
separate processes, inside a loopback-only network namespace, with a probe that watches them.

Start order makes every transition count: learner, policy and evaluator start first (the
policy has the learner's first weights before the robot moves); the sim starts with
``wait_for_recorder: true`` and stays still until the probe (named ``recorder``) subscribes
to everything it publishes, which the probe does only once the sim is discovered and a
second has passed, so the learner's and evaluator's subscriptions are matched too. The
evaluator runs under ``nice``: it evaluates stamped snapshots (queue_size > 1), so when it
runs changes nothing but how long the queue takes to drain, and the learner and the sim keep
the CPU. Every process is its own process group, killed when the graph closes.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]
REALTIME_PARAMS = REPO / "config" / "pendulum_realtime.yaml"


def ensure_netns(script: str) -> None:
    """Re-run this script inside tools/in_netns.sh unless already in such a namespace."""
    from rosnet import netns_problem

    if netns_problem() is None:
        return
    if os.environ.get("_GTMBMF_BENCH_NETNS"):
        raise SystemExit(netns_problem())
    os.environ["_GTMBMF_BENCH_NETNS"] = "1"
    tool = str(REPO / "tools" / "in_netns.sh")
    os.execv(tool, [tool, sys.executable, str(Path(script).resolve()), *sys.argv[1:]])


def write_params(path: Path, shared: dict[str, Any], blocks: dict[str, dict[str, Any]],
                 base: Path = REALTIME_PARAMS) -> Path:
    """``base`` with ``shared`` merged into its ``/**`` block and ``blocks`` into the node
    blocks. Node-only settings go to the node's block: a ``-p`` on the command line is a
    ``/**`` value, which a ``/sim`` block in the file would beat."""
    doc = yaml.safe_load(base.read_text())
    doc["/**"]["ros__parameters"].update(shared)
    for node, values in blocks.items():
        doc.setdefault(f"/{node}", {"ros__parameters": {}})["ros__parameters"].update(values)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def number(v: str | None, default: float = float("nan")) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return default


class RealtimeGraph:
    """One run of the graph; use as a context manager (everything ends on exit)."""

    NODES = ("learner", "policy", "evaluator", "sim")

    def __init__(self, params: Path, log_dir: Path, evaluator_nice: int = 10) -> None:
        from probe import Probe
        from rosnet import RosNet

        self.params, self.nice = params, evaluator_nice
        self.net = RosNet(log_dir=log_dir)
        self.probe = Probe(self.net.domain_id, name="recorder")
        self.procs: dict[str, Any] = {}
        self.stopped: set[str] = set()
        for name in ("learner_status", "sim_status", "policy_status", "evaluator_status"):
            self.probe.listen(name, status=True)
        self.probe.listen("evaluation", {})
        self.seqs: dict[str, list[int]] = {}
        self.counts: dict[str, int] = {}

    def _stream_listeners(self) -> None:
        """The sim's streams as seq numbers (for gap checks) or counts only: a long run
        keeps no messages. They are the subscriptions that release the sim (the probe is its
        recorder), so they are made only in start()."""
        from gtmbmf_ros.wire import load_schema

        for name in ("observation", "transition", "command", "reward", "episode",
                     "joint_states"):
            s = load_schema(name)
            seq = name in ("observation", "transition", "command")
            self.seqs[name], self.counts[name] = [], 0

            def cb(msg, name=name, s=s, seq=seq):
                self.counts[name] += 1
                if seq:
                    self.seqs[name].append(int(msg.data[0]))   # seq is segment 0
            self.probe.node.create_subscription(s.msg_type(), s.topic, cb, s.qos_profile())
            self.probe.subscribed.add(s.topic)

    def __enter__(self) -> "RealtimeGraph":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- start ---------------------------------------------------------------------------
    def _spawn(self, node: str) -> None:
        args = ["--ros-args", "--params-file", str(self.params)]
        if node == "evaluator" and self.nice:
            argv = ["nice", "-n", str(self.nice), sys.executable, "-m",
                    "gtmbmf_ros.nodes.evaluator", *args]
            self.procs[node] = self.net._popen(argv, None, node)
        else:
            self.procs[node] = self.net.spawn_node(f"gtmbmf_ros.nodes.{node}", args)

    def start(self, timeout: float = 120.0) -> None:
        p = self.probe
        for node in ("learner", "policy", "evaluator"):
            self._spawn(node)
        self.wait(lambda: p.messages("learner_status") and p.messages("evaluator_status") and
                  any(m.get("waiting_for_weights") == "0"
                      for m in p.messages("policy_status")),
                  timeout, "learner, evaluator and a policy holding weights")
        self.wait(lambda: self._subscribed("/transition", {"learner", "evaluator"})
                  and self._subscribed("/observation", {"policy"}), timeout,
                  "the learner's, evaluator's and policy's subscriptions")
        self._spawn("sim")
        self.wait(lambda: p.messages("sim_status") and all(
            p.node.get_publishers_info_by_topic(f"/{t}") for t in
            ("observation", "transition", "reward", "episode", "joint_states")), timeout,
            "the sim")
        time.sleep(1.0)          # its endpoints match the learner's and evaluator's meanwhile
        if p.messages("sim_status")[-1].get("sim_steps") != "0":
            raise RuntimeError("the sim moved before the recorder subscribed")
        self._stream_listeners()
        p.hold_sim()             # subscribed to all it publishes: now the robot starts
        self.t0 = time.monotonic()

    def _subscribed(self, topic: str, nodes: set[str]) -> bool:
        have = {i.node_name for i in self.probe.node.get_subscriptions_info_by_topic(topic)}
        return nodes <= have

    def wait(self, pred, timeout: float, what: str):
        end = time.monotonic() + timeout
        while True:
            self.check_alive()
            value = pred()
            if value:
                return value
            if time.monotonic() > end:
                raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}\n"
                                   + self.net.all_output()[-6000:])
            time.sleep(0.1)

    def check_alive(self) -> None:
        dead = {n: p.returncode for n, p in self.procs.items()
                if n not in self.stopped and p.poll() is not None}
        if dead:
            raise RuntimeError(f"node(s) exited during the run: {dead}\n"
                               + self.net.all_output()[-6000:])

    # -- observe -------------------------------------------------------------------------
    def latest(self, key: str) -> dict[str, str]:
        msgs = self.probe.messages(key)
        return msgs[-1] if msgs else {}

    def fresh(self, key: str, timeout: float = 10.0) -> dict[str, str]:
        """A status message that arrived after this call."""
        n = len(self.probe.messages(key))
        self.wait(lambda: len(self.probe.messages(key)) > n, timeout, f"a fresh {key}")
        return self.probe.messages(key)[-1]

    def pids(self) -> dict[str, int]:
        return {n: p.pid for n, p in self.procs.items() if p.poll() is None}

    # -- stop ----------------------------------------------------------------------------
    def stop(self, nodes: tuple[str, ...], timeout: float = 60.0) -> dict[str, int | None]:
        """SIGINT each node's group in order and wait for it: its exit code (None: killed)."""
        import signal

        codes = {}
        for n in nodes:
            self.stopped.add(n)
            p = self.procs.get(n)
            if p is None or p.poll() is not None:
                codes[n] = None if p is None else p.returncode
                continue
            os.killpg(p.pid, signal.SIGINT)
            try:
                codes[n] = p.wait(timeout)
            except Exception:
                codes[n] = None
        return codes

    def close(self) -> None:
        try:
            self.probe.close()
        finally:
            self.net.close()
