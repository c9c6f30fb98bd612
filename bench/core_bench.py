"""Issue-2 bench: steps to a 10-episode eval >= -200 on the MuJoCo pendulum, GT-Mb-Mf vs DDPG,
and planner milliseconds for K in {20, 100, 1000}, H = 5, batch 64, side by side in one run.

    .venv/bin/python bench/core_bench.py [--seeds 5] [--budget 10000] [--out runs/bench_core]

Runs are resumable: a finished (method, seed) run directory is reused.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median, run_training, steps_to  # noqa: E402

from gtmbmf_ros.core.networks import Actor, Critic, WorldModel  # noqa: E402
from gtmbmf_ros.core.planner import PlannerSettings, plan  # noqa: E402

METHODS = {"gtmbmf": {"algo": "gtmbmf"}, "ddpg": {"algo": "ddpg"}}


def planner_ms(k: int, horizon: int = 5, batch: int = 64, reps: int = 20) -> float:
    torch.manual_seed(0)
    low, high = torch.tensor([-2.0]), torch.tensor([2.0])
    actor, critic = Actor(3, 1, [256, 256], low, high), Critic(3, 1, [256, 256])
    model = WorldModel(3, 1, [128])
    s = torch.randn(batch, 3)
    settings = PlannerSettings(horizon, k, 0.99, low, high)
    plan(s, settings, model, actor, actor, critic)   # warm-up
    t0 = time.perf_counter()
    for _ in range(reps):
        plan(s, settings, model, actor, actor, critic)
    return (time.perf_counter() - t0) / reps * 1000


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--budget", type=int, default=10_000)
    ap.add_argument("--config", default="config/pendulum.yaml")
    ap.add_argument("--out", default="runs/bench_core")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print("planner (H=5, batch 64, 1 thread):")
    for k in (20, 100, 1000):
        print(f"  K={k:5d}: {planner_ms(k):8.2f} ms")
    results: dict[str, list] = {}
    for method, over in METHODS.items():
        for seed in range(args.seeds):
            evals = run_training(args.config, {**over, "seed": seed, "total_steps": args.budget,
                                               "eval_every": 1, "eval_episodes": 10,
                                               "checkpoint_every": 5},
                                 Path(args.out) / f"{method}_s{seed}")
            results.setdefault(method, []).append(steps_to(evals, -200.0))
            print(f"  {method} seed {seed}: steps to eval >= -200: {results[method][-1]}",
                  flush=True)
    print(f"\nsteps to 10-episode eval >= -200 (budget {args.budget}, None = not reached):")
    meds = {}
    for method, steps in results.items():
        reached = [s if s is not None else float("inf") for s in steps]
        meds[method] = median(reached)
        print(f"  {method:7s} per seed {steps}  median {meds[method]}")
    print(f"target: GT-Mb-Mf median <= 3000 and <= 0.5 x DDPG; "
          f"measured {meds['gtmbmf']} vs DDPG {meds['ddpg']} "
          f"(ratio {meds['gtmbmf'] / meds['ddpg']:.2f})")


if __name__ == "__main__":
    main()
