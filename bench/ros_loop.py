"""Issue-3 bench: env steps/s of the 3-node lockstep ROS loop next to the in-process trainer,
same config, one run (ratio target >= 0.7).

    .venv/bin/python bench/ros_loop.py [--steps 2000] [--set name=value ...]

The ROS run goes through tools/in_netns.sh (loopback-only network namespace). Throughput is
measured between the first and the last training episode's end (episodes.csv wall_s), so
process start-up and discovery are left out of both; evaluation is off.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from gtmbmf_ros.core.config import load_config  # noqa: E402
from gtmbmf_ros.core.results import read_csv  # noqa: E402
from gtmbmf_ros.core.trainer import Trainer, parse_overrides  # noqa: E402


def steps_per_s(episodes_csv: Path) -> float:
    rows = read_csv(episodes_csv)
    first, last = rows[0], rows[-1]
    return (int(last["env_steps"]) - int(first["env_steps"])) / \
        (float(last["wall_s"]) - float(first["wall_s"]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--config", default=str(REPO / "config" / "pendulum.yaml"))
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--launch-extra", action="append", default=[],
                    help="extra launcher arguments (e.g. record:=true)")
    args = ap.parse_args()
    over = {**parse_overrides(args.set), "total_steps": args.steps, "eval_every": 0,
            "checkpoint_every": 0}
    tmp = Path(tempfile.mkdtemp(prefix="bench_ros_loop_"))
    Trainer(load_config(args.config, over), tmp / "inproc", quiet=True).train()
    inproc = steps_per_s(tmp / "inproc" / "episodes.csv")
    cmd = [str(REPO / "tools" / "in_netns.sh"), sys.executable, "-m", "gtmbmf_ros.launch",
           "--params-file", args.config, "--out", str(tmp / "ros")]
    for k, v in over.items():
        cmd += ["--set", f"{k}={v}"]
    subprocess.run(cmd + args.launch_extra, check=True, cwd=REPO, stdout=subprocess.DEVNULL)
    ros = steps_per_s(tmp / "ros" / "episodes.csv")
    print(f"config {args.config} {over}")
    print(f"in-process trainer : {inproc:8.1f} env steps/s")
    print(f"3-node ROS lockstep: {ros:8.1f} env steps/s")
    print(f"ratio ROS / in-process: {ros / inproc:.2f} (target >= 0.7)")


if __name__ == "__main__":
    main()
