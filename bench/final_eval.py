"""Evaluate finished runs' final policies on one large, shared set of start states.

    .venv/bin/python bench/final_eval.py --episodes 100 runs/ext20k/*_s*

The training-time eval (10 episodes from reset seeds ``seed + 1e6 + i``) gives seeds overlapping
but not equal sets of start states, so part of the spread between seeds is which states a seed
was given: on the pendulum, a start hanging still at the bottom costs about -380 and one near
the top about -2.
This script loads each run's ``checkpoint.pt`` (read-only) and runs ``--episodes``
deterministic episodes from the same resets for every run (seeds ``--seed-base + i``, far from
the training and training-eval seeds), printing the mean and its standard error, and writing
``final_eval.csv`` in the first run's parent folder unless ``--csv`` says otherwise.
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

from gtmbmf_ros.core.agent import Agent
from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.config import from_dict
from gtmbmf_ros.core.seeding import seed_everything
from gtmbmf_ros.core.trainer import env_spaces, episode_returns
from gtmbmf_ros.envs import make_env

SEED_BASE = 50_000_000


def run_returns(run: Path, episodes: int, seed_base: int) -> tuple[str, int, np.ndarray]:
    """The run's algo, env steps trained and per-episode returns of its deterministic policy."""
    payload = load_checkpoint(run / "checkpoint.pt")
    cfg = from_dict(payload["config"])
    seed_everything(cfg.trainer.seed, 1)
    env = make_env(cfg.trainer.env_id, seed=seed_base)
    agent = Agent(*env_spaces(env), cfg, seed=cfg.trainer.seed)
    agent.load_state_dict(payload["agent"])
    returns = episode_returns(lambda o: agent.act(o, explore=False), env, episodes, seed_base,
                             agent.start_episode)
    return cfg.schedule.algo, int(payload["agent"]["counters"]["env_steps"]), np.asarray(returns)


def sem(returns: np.ndarray) -> float:
    """Standard error of the mean return (0 for a single episode)."""
    return float(returns.std(ddof=1) / math.sqrt(len(returns))) if len(returns) > 1 else 0.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed-base", type=int, default=SEED_BASE)
    ap.add_argument("--csv", type=Path, default=None)
    args = ap.parse_args()
    rows = []
    for run in args.runs:
        if not (run / "checkpoint.pt").exists():
            print(f"{run}: no checkpoint.pt, skipped", file=sys.stderr)
            continue
        algo, steps, rets = run_returns(run, args.episodes, args.seed_base)
        err = sem(rets)
        rows.append({"run": str(run), "algo": algo, "env_steps": steps, "episodes": len(rets),
                     "mean": round(float(rets.mean()), 1), "sem": round(err, 1),
                     "min": round(float(rets.min()), 1), "max": round(float(rets.max()), 1)})
        print(f"{run}  {algo:7s} @ {steps:>7d} steps: {rets.mean():8.1f} +- {err:.1f} "
              f"(sem, {len(rets)} episodes; min {rets.min():.0f}, max {rets.max():.0f})", flush=True)
    if not rows:
        sys.exit("no run with a checkpoint")
    out = args.csv or Path(args.runs[0]).parent / "final_eval.csv"
    with out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for algo in sorted({r["algo"] for r in rows}):
        means = [r["mean"] for r in rows if r["algo"] == algo]
        print(f"{algo}: median over {len(means)} runs {float(np.median(means)):.1f}; "
              f"per run {means}")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
