"""Shared helpers for bench scripts: run one seeded training and read steps-to-threshold."""
from __future__ import annotations

import json
import platform
import re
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


def parse_variants(text: str | None) -> dict[str, dict[str, str]]:
    """``--variants "NAME:k=v,k=v;NAME2:..."`` -> {NAME: {k: value text}}, the one syntax of
    every bench. A comma inside [...] belongs to a list value (``actor_hidden=[128,128]``).
    An item that is not NAME:k=v,... stops the bench with one line."""
    out: dict[str, dict[str, str]] = {}
    for item in filter(None, (text or "").split(";")):
        name, _, sets = item.partition(":")
        pairs = [kv for kv in re.split(r",(?![^\[]*\])", sets) if kv.strip()]
        if not name.strip() or not pairs or any("=" not in kv for kv in pairs):
            raise SystemExit(f"--variants: {item!r} is not NAME:key=value,...")
        out[name.strip()] = {k.strip(): v.strip() for k, v in (kv.split("=", 1) for kv in pairs)}
    return out


def steps_to(evals: list[dict], threshold: float) -> int | None:
    for r in evals:
        if float(r["eval_return"]) >= threshold:
            return int(r["env_steps"])
    return None


def median(xs: list[float]) -> float:
    s = sorted(xs)
    n = len(s)
    return float("nan") if n == 0 else (s[n // 2] if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2)
