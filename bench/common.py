"""Shared helpers for bench scripts: run one seeded training and read steps-to-threshold."""
from __future__ import annotations

import json
from pathlib import Path

from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.core.trainer import Trainer


def run_training(config: str, overrides: dict, out: Path) -> list[dict]:
    """Train (or reuse a finished run in ``out``: the benches are resumable) and return evals."""
    done = out / "done.json"
    if not done.exists():
        cfg = load_config(config, {**overrides, "resume": (out / "checkpoint.pt").exists(),
                                   "overwrite": not (out / "checkpoint.pt").exists()})
        Trainer(cfg, out, quiet=True).train()
        done.write_text(json.dumps(overrides))
    return read_csv(out / "evals.csv")


def steps_to(evals: list[dict], threshold: float) -> int | None:
    for r in evals:
        if float(r["eval_return"]) >= threshold:
            return int(r["env_steps"])
    return None


def median(xs: list[float]) -> float:
    s = sorted(xs)
    n = len(s)
    return float("nan") if n == 0 else (s[n // 2] if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2)
