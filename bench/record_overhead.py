"""Recording overhead: the same short ROS training run with and without the recorder.

    tools/in_netns.sh .venv/bin/python bench/record_overhead.py [--steps 2000] [--repeats 1]
        [--out runs/bench_record] [--params-file config/pendulum.yaml]

For each repeat it runs ``python -m gtmbmf_ros.launch --set total_steps=N`` once plain and
once with ``record:=true`` (alternating, plain first), and reports per mode: wall time,
env steps / wall (start-up and shutdown included), the loop's own steps/s (first to last
training-episode end in the learner's episodes.csv), the cost (1 - recorded / plain), and for the recorded runs the bag count,
bytes on disk, transitions recorded vs env steps, and the recorder's CPU time (from
/proc, sampled while it runs). Results go to OUT/record_overhead.json and stdout.

Needs the sim / policy / learner nodes and a loopback-only network namespace (DDS must not
multicast on the host network): run it through tools/in_netns.sh.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _cpu_seconds(pid: int) -> float:
    """utime + stime of one process (clock ticks -> s)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / tick
    except (OSError, IndexError, ValueError):
        pass
    return total


def _find_recorder(launcher_pid: int) -> int | None:
    """The recorder child of this launcher (its parent pid is the launcher)."""
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            cmd = (p / "cmdline").read_bytes()
            ppid = int((p / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if ppid == launcher_pid and b"gtmbmf_ros.nodes.recorder" in cmd:
            return int(p.name)
    return None


def run_once(params: Path | None, steps: int, out: Path, record: bool) -> dict:
    if out.exists():
        shutil.rmtree(out)
    cmd = [sys.executable, "-m", "gtmbmf_ros.launch", "--out", str(out),
           "--set", f"total_steps={steps}"]
    if params:
        cmd += ["--params-file", str(params)]
    if record:
        cmd += ["record:=true"]
    log = open(out.parent / f"{out.name}.log", "wb")
    t0 = time.monotonic()
    p = subprocess.Popen(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
    rec_pid, rec_cpu = None, 0.0
    while p.poll() is None:
        time.sleep(0.5)
        if record:
            rec_pid = rec_pid or _find_recorder(p.pid)
            if rec_pid:
                rec_cpu = max(rec_cpu, _cpu_seconds(rec_pid))
    wall = time.monotonic() - t0
    log.close()
    res = {"record": record, "rc": p.returncode, "wall_s": round(wall, 2)}
    ep_csv = out / "episodes.csv"
    if ep_csv.exists():
        from gtmbmf_ros.core.results import read_csv

        rows = read_csv(ep_csv)
        env_steps = int(rows[-1]["env_steps"]) if rows else 0
        res.update(env_steps=env_steps, episodes=len(rows),
                   steps_per_s=round(env_steps / wall, 1) if wall else None)
        if len(rows) >= 2:   # the loop itself: first to last training-episode end (no start-up,
            # no shutdown; eval episodes in between count as loop time, not as steps)
            dt = float(rows[-1]["wall_s"]) - float(rows[0]["wall_s"])
            ds = int(rows[-1]["env_steps"]) - int(rows[0]["env_steps"])
            res["loop_steps_per_s"] = round(ds / dt, 2) if dt > 0 else None
    if record:
        from gtmbmf_ros.bags.reader import list_episodes

        bag_root = out / "bags"
        infos = list_episodes(bag_root) if bag_root.exists() else []
        size = sum(f.stat().st_size for f in bag_root.rglob("*") if f.is_file()) \
            if bag_root.exists() else 0
        res.update(bags=len(infos),
                   bags_complete=sum(i.status == "complete" for i in infos),
                   train_transitions=sum(i.steps or 0 for i in infos if i.eval is False),
                   bag_bytes=size, recorder_cpu_s=round(rec_cpu, 2))
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "bench_record")
    ap.add_argument("--params-file", type=Path, default=None)
    args = ap.parse_args(argv)
    ifs = sorted(n for _, n in socket.if_nameindex())
    if ifs != ["lo"]:
        print(f"refusing to run on the host network (interfaces {ifs}); use "
              f"tools/in_netns.sh {sys.executable} bench/record_overhead.py", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    for r in range(args.repeats):
        for record in (False, True):
            res = run_once(args.params_file, args.steps,
                           args.out / f"{'rec' if record else 'plain'}{r}", record)
            print(json.dumps(res), flush=True)
            results.append(res)
    summary = {}
    for mode in (False, True):
        rs = [x for x in results if x["record"] is mode and x.get("rc") == 0]
        if rs:
            summary["record" if mode else "plain"] = {
                k: sorted(x.get(k) or 0 for x in rs)[len(rs) // 2]
                for k in ("wall_s", "steps_per_s", "loop_steps_per_s")}
    if "plain" in summary and "record" in summary:
        p, r = summary["plain"], summary["record"]
        # cost = share of loop throughput lost: 1 - recorded / plain
        for k in ("steps_per_s", "loop_steps_per_s"):
            if p[k] and r[k]:
                summary[f"cost_{k}"] = round(1 - r[k] / p[k], 3)
    out = {"steps": args.steps, "repeats": args.repeats, "runs": results, "summary": summary}
    (args.out / "record_overhead.json").write_text(json.dumps(out, indent=2))
    print(json.dumps(summary, indent=2))
    return 0 if all(x.get("rc") == 0 for x in results) else 1


if __name__ == "__main__":
    sys.exit(main())
