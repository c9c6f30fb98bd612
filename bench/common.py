"""Shared helpers for bench scripts: run one seeded training and read steps-to-threshold."""
from __future__ import annotations

import json
import platform
import time
from importlib import metadata
from pathlib import Path

from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.core.trainer import Trainer


# what moves a float32 trajectory without any change to the code (a HalfCheetah table did not
# reproduce on another CPU with the same commit, docs/results.md "Session 21")
PACKAGES = ("torch", "numpy", "mujoco", "gymnasium")


def machine() -> dict:
    """The CPU, its vector extensions and the numeric packages this process runs with."""
    cpu, flags = platform.processor() or platform.machine(), set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                cpu = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
                break
    except OSError:
        pass
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {"cpu": cpu, "avx512f": "avx512f" in flags, "amx_bf16": "amx_bf16" in flags,
            **versions, "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def note_machine(out: Path) -> None:
    """Append this process's machine to ``out/machine.json``: one entry per training segment,
    so a run resumed elsewhere says so."""
    path = out / "machine.json"
    seen = json.loads(path.read_text()) if path.exists() else []
    out.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps([*seen, machine()], indent=1))
    tmp.replace(path)


def run_training(config: str, overrides: dict, out: Path) -> list[dict]:
    """Train (or reuse a finished run in ``out``: the benches are resumable) and return evals."""
    done = out / "done.json"
    if not done.exists():
        note_machine(out)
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
