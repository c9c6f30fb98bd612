"""Scale-out bench (issue 7): one learner fed by N = 1, 2, 4 lockstep sim+policy pairs.

    tools/in_netns.sh .venv/bin/python bench/scale_out.py [--pairs 1 2 4] [--steps 1600]
        [--params-file config/pendulum.yaml] [--set name=value ...] [--out runs/bench_scale]

For each N it runs ``python -m gtmbmf_ros.launch --pairs N`` with ``total_steps = steps / N``
per pair (the same training steps in total, so the same number of episodes through the one
schedule; evaluation off), and samples, with an rclpy probe, ``/learner_status`` (env_steps,
updates, inbox, ingested/<ns>) and every pair's ``sim_status`` (sim_steps, sent_train,
ingested). It reports:

* env steps/s: all sims' steps per second (training only, evaluation is off), and the
  learner's ingest rate (training transitions into the buffer per second) and update rate
  (Agent.update calls per second, one per ingested transition once learning_starts is met),
  all over the window from the first status sample with env_steps >= learning_starts to the
  last sample before the learner finished;
* lag: the largest learner inbox backlog seen, the largest ``sent_train - ingested`` any sim
  saw (lockstep back-pressure bounds it by max_lag + 1), and the largest spread between the
  pairs' ``ingested`` counts (how evenly the one learner serves them).

Results go to OUT/scale_out.json and stdout. Not in a loopback-only network namespace, the
script re-runs itself through tools/in_netns.sh (DDS must not multicast on the host network).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from gtmbmf_ros.launch import ros_value  # noqa: E402


def in_loopback_netns() -> bool:
    return sorted(n for _, n in socket.if_nameindex()) == ["lo"]


class StatusProbe:
    """Collects (receive time, decoded status) from the learner and every sim."""

    def __init__(self, domain_id: int, namespaces: list[str]) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        from gtmbmf_ros.wire import decode_status, load_schema
        from gtmbmf_ros.wire.status import as_number

        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Node("bench_probe", context=self.ctx)
        self.samples: dict[str, list[tuple[float, dict]]] = {}
        self.lock = threading.Lock()

        def listen(schema: str, topic: str) -> None:
            s = load_schema(schema)

            def cb(msg, key=topic):
                values = {k: as_number(v) for k, v in decode_status(msg).items()}
                with self.lock:
                    self.samples.setdefault(key, []).append((time.monotonic(), values))
            self.node.create_subscription(s.msg_type(), topic, cb, s.qos_profile())

        listen("learner_status", "/learner_status")
        for ns in namespaces:
            listen("sim_status", f"{ns}/sim_status")
        self.exec = SingleThreadedExecutor(context=self.ctx)
        self.exec.add_node(self.node)
        self._stop = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self._stop and self.ctx.ok():
            self.exec.spin_once(timeout_sec=0.05)

    def close(self) -> dict[str, list[tuple[float, dict]]]:
        self._stop = True
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.ctx.try_shutdown()
        return self.samples


def _at(series: list[tuple[float, float]], t: float) -> float:
    """A counter's value at time t, linear between samples (clamped at the ends)."""
    if not series:
        return float("nan")
    if t <= series[0][0]:
        return series[0][1]
    for (t0, v0), (t1, v1) in zip(series, series[1:]):
        if t0 <= t <= t1:
            return v0 + (v1 - v0) * (t - t0) / (t1 - t0) if t1 > t0 else v1
    return series[-1][1]


def _cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def _children(ppid: int) -> dict[int, str]:
    """pid -> node module of the launcher's children."""
    out = {}
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            cmd = (p / "cmdline").read_bytes().split(b"\0")
            parent = int((p / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if parent == ppid:
            mod = next((c.decode() for c in cmd if c.startswith(b"gtmbmf_ros.nodes.")), "?")
            out[int(p.name)] = mod.rsplit(".", 1)[-1]
    return out


def run_pairs(n: int, args, overrides: dict, out: Path, domain_id: int) -> dict:
    if out.exists():
        shutil.rmtree(out)
    namespaces = [""] if n == 1 else [f"/env{i}" for i in range(n)]
    per_pair = args.steps // n
    over = {"status_period": 0.25, **overrides, "total_steps": per_pair, "eval_every": 0,
            "checkpoint_every": 0}
    cmd = [sys.executable, "-m", "gtmbmf_ros.launch", "--params-file", str(args.params_file),
           "--out", str(out), "--pairs", str(n)]
    for k, v in over.items():
        cmd += ["--set", f"{k}={ros_value(v)}"]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED="1")
    probe = StatusProbe(domain_id, namespaces)
    out.mkdir(parents=True)
    t0 = time.monotonic()
    cpu: dict[str, list[tuple[float, float]]] = {}     # node kind -> (t, cpu s summed)
    with open(out / "launch.log", "wb") as log:
        proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)
        kids: dict[int, str] = {}
        while proc.poll() is None:
            if time.monotonic() - t0 > args.timeout:
                proc.terminate()
                proc.wait(30)
                raise SystemExit(f"N={n}: timed out; see {out}/launch.log")
            if len(kids) < 2 * n + 1:
                kids = _children(proc.pid)
            now, per_kind = time.monotonic(), {}
            for pid, kind in kids.items():
                c = _cpu_seconds(pid)
                if c == c:                       # not nan (the process is still there)
                    per_kind[kind] = per_kind.get(kind, 0.0) + c
            for kind, c in per_kind.items():
                cpu.setdefault(kind, []).append((now, c))
            time.sleep(0.25)
    wall = time.monotonic() - t0
    time.sleep(0.2)
    samples = probe.close()
    if proc.returncode != 0:
        raise SystemExit(f"N={n}: launcher exited with {proc.returncode}; see {out}/launch.log")
    learner = samples.get("/learner_status", [])
    starts = over.get("learning_starts", args.learning_starts)
    t_start = next((t for t, v in learner if v.get("env_steps", 0) >= starts), None)
    if t_start is None or len(learner) < 3:
        raise SystemExit(f"N={n}: too few learner_status samples ({len(learner)})")
    t_end = learner[-1][0]
    span = t_end - t_start

    def rate(series):
        return (_at(series, t_end) - _at(series, t_start)) / span

    def counter(samples_, key):
        return [(t, float(v[key])) for t, v in samples_ if key in v]

    sims = [samples.get(f"{ns}/sim_status", []) for ns in namespaces]
    sim_rates = [rate(counter(s, "sim_steps")) for s in sims]
    keys = [f"ingested{ns}" for ns in namespaces] if n > 1 else []
    spread = max((max(v[k] for k in keys) - min(v[k] for k in keys)
                  for _, v in learner if keys and all(k in v for k in keys)), default=0)
    last = learner[-1][1]
    return {
        "pairs": n, "steps_per_pair": per_pair, "wall_s": round(wall, 1),
        "window_s": round(span, 1),
        "env_steps_per_s": round(sum(sim_rates), 1),
        "env_steps_per_s_per_pair": [round(r, 1) for r in sim_rates],
        "ingest_per_s": round(rate(counter(learner, "env_steps")), 1),
        "updates_per_s": round(rate(counter(learner, "updates")), 1),
        "cpu_cores": {k: round(rate(v), 2) for k, v in sorted(cpu.items())},
        "max_inbox": max(int(v.get("inbox", 0)) for _, v in learner),
        "max_sim_lag": max((int(v["sent_train"]) - int(v["ingested"])
                            for s in sims for _, v in s), default=0),
        "max_ingested_spread": spread,
        "learner_env_steps": int(last.get("env_steps", 0)),
        "status_samples": len(learner),
        "lost": int(last.get("lost", 0)), "resyncs": max(
            (int(v.get("resyncs", 0)) for s in sims for _, v in s), default=0),
    }


def median_result(rs: list[dict]) -> dict:
    """Median of each number over repeats (lists and the rest from the first run)."""
    out = dict(rs[0])
    for k, v in rs[0].items():
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            xs = sorted(r[k] for r in rs)
            out[k] = xs[len(xs) // 2] if len(xs) % 2 else (xs[len(xs) // 2 - 1] +
                                                            xs[len(xs) // 2]) / 2
    out["cpu_cores"] = {k: sorted(r["cpu_cores"].get(k, 0.0) for r in rs)[len(rs) // 2]
                        for k in rs[0]["cpu_cores"]}
    for k in ("pairs", "steps_per_pair"):
        out[k] = rs[0][k]
    for k in ("max_inbox", "max_sim_lag", "max_ingested_spread", "lost", "resyncs"):
        out[k] = max(r[k] for r in rs)          # worst case, not the median
    out["repeats"] = len(rs)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pairs", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--steps", type=int, default=1600,
                    help="training steps in total (split evenly over the pairs)")
    ap.add_argument("--params-file", type=Path, default=REPO / "config" / "pendulum.yaml")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "bench_scale")
    ap.add_argument("--repeats", type=int, default=1,
                    help="rounds over --pairs (alternating order: 1 2 4 4 2 1 ...); the "
                    "table shows the median of each figure")
    ap.add_argument("--timeout", type=float, default=900)
    args = ap.parse_args()
    if not in_loopback_netns():
        os.execv(str(REPO / "tools" / "in_netns.sh"),
                 [str(REPO / "tools" / "in_netns.sh"), sys.executable, *sys.argv])
    import yaml

    overrides = {}
    for item in args.set:
        k, _, v = item.partition("=")
        overrides[k] = yaml.safe_load(v)
    # one snapshot of the params file for every run (the file may change while we measure)
    args.out.mkdir(parents=True, exist_ok=True)
    text = args.params_file.read_text()
    source, args.params_file = args.params_file, args.out / "params.yaml"
    args.params_file.write_text(text)
    shared = yaml.safe_load(text)["/**"]["ros__parameters"]
    shared.update(overrides)
    args.learning_starts = int(shared.get("learning_starts", 1))
    load = [os.getloadavg()[0]]
    runs: dict[int, list[dict]] = {n: [] for n in args.pairs}
    order = []
    for k in range(args.repeats):
        order += args.pairs if k % 2 == 0 else args.pairs[::-1]
    for i, n in enumerate(order):
        r = run_pairs(n, args, overrides, args.out / f"pairs{n}_{i}", domain_id=40 + i % 60)
        runs[n].append(r)
        print(json.dumps(r), flush=True)
    load.append(os.getloadavg()[0])
    results = [median_result(runs[n]) for n in args.pairs]
    keys = ("actor_hidden", "critic_hidden", "model_hidden", "batch_size", "algo",
            "pretrain_episodes", "horizon", "reduce_every", "num_samples", "plan_batch",
            "plan_sampling", "random_steps", "learning_starts", "max_lag", "threads")
    config = {k: shared[k] for k in keys if k in shared}
    (args.out / "scale_out.json").write_text(json.dumps(
        {"params_file": str(source), "config": config, "steps": args.steps,
         "overrides": overrides, "cpus": os.cpu_count(), "loadavg_1min": load,
         "runs": runs, "results": results}, indent=1))
    print(f"\nparams {source} ({config}), {args.steps} training steps in total per run, "
          f"evaluation off, {os.cpu_count()} CPUs, 1-min load average {load[0]:.2f} at the "
          f"start, {load[1]:.2f} at the end, {args.repeats} round(s) (median)")
    print(f"{'pairs':>5} {'env steps/s':>11} {'ingest/s':>9} {'updates/s':>9} "
          f"{'max inbox':>9} {'max sim lag':>11} {'max spread':>10} {'learner CPU':>11} "
          f"{'graph CPU':>9} {'wall s':>7}")
    for r in results:
        c = r["cpu_cores"]
        print(f"{r['pairs']:>5} {r['env_steps_per_s']:>11.1f} {r['ingest_per_s']:>9.1f} "
              f"{r['updates_per_s']:>9.1f} {r['max_inbox']:>9} {r['max_sim_lag']:>11} "
              f"{r['max_ingested_spread']:>10} {c.get('learner', float('nan')):>11.2f} "
              f"{sum(c.values()):>9.2f} {r['wall_s']:>7.1f}")
    print("(CPU in cores busy over the window; max sim lag = sent_train - ingested as a sim "
          "saw it, bounded by max_lag + 1)")


if __name__ == "__main__":
    main()
