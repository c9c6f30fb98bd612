"""Issue-16 bench 4a: wall-clock seconds to the first 10-episode evaluation >= -200 on the
pendulum: GT-Mb-Mf (shipped config) vs our DDPG (same file, algo=ddpg) vs SB3 SAC (rl-zoo).

    make bench-venv        # stable-baselines3, torch kept at the pinned CPU build
    .venv/bin/python bench/wallclock.py [--seeds 5] [--methods gtmbmf,ddpg,sac]
                                        [--budget 4000] [--out runs/wallclock]
                                        [--variants "pe4bf16:plan_every=4,plan_precision=bf16"]

``--variants NAME:k=v,...;...`` adds GT-Mb-Mf with those settings over the config file as
method ``gtmbmf_NAME`` (interleaved with the others, as any method).

Every method is evaluated after every training episode (200 steps): 10 deterministic episodes
reset with seed + EVAL_SEED_OFFSET + i, the trainer's protocol (for SB3, as in
bench/sb3_compare.py). The clock counts training only: evaluation time is measured and left
out for all three (it would otherwise dominate the cheap methods), and so is set-up (model
construction, imports). Besides wall seconds each run records the process CPU seconds of the
same stretches (one torch thread everywhere), which the other engineers' load on the shared
cores disturbs less. Each (method, seed) runs in its own process, methods interleaved per
seed so machine noise hits them alike; a run whose JSON exists is skipped (resumable).

Reported: per method the median and the spread (min..max) over seeds of the first crossing
(wall s, CPU s, env steps) and of the sustained one (after which every evaluation within the
budget stays >= -200; none if the last is below). Target: GT-Mb-Mf's median first crossing
at most SB3 SAC's. Results: OUT/<method>_s<seed>.json, summary.json, summary.csv.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(Path(__file__).resolve().parent)]
import common  # noqa: E402

ENV = "gtmbmf/MujocoPendulum-v0"
THRESHOLD = -200.0
METHODS = ("gtmbmf", "ddpg", "sac")
SAC_ZOO = {"learning_rate": 1e-3}     # rl-baselines3-zoo hyperparams/sac.yml, Pendulum-v1


class Clock:
    """Wall and CPU seconds of the stretches between start() and stop()."""

    def __init__(self) -> None:
        self.wall = self.cpu = 0.0

    def start(self) -> None:
        self._w, self._c = time.perf_counter(), time.process_time()

    def stop(self) -> None:
        self.wall += time.perf_counter() - self._w
        self.cpu += time.process_time() - self._c


def crossings(rows: list[dict], threshold: float = THRESHOLD) -> tuple[dict | None, dict | None]:
    first = next((r for r in rows if r["eval_return"] >= threshold), None)
    sustained = None
    for r in reversed(rows):
        if r["eval_return"] < threshold:
            break
        sustained = r
    return first, sustained


def parse_variants(text: str | None) -> dict[str, dict[str, str]]:
    """"NAME:k=v,k=v;NAME2:..." -> {"gtmbmf_NAME": {k: v}} (values parsed by the config)."""
    return {f"gtmbmf_{name}": sets for name, sets in common.parse_variants(text).items()}


def run_ours(method: str, seed: int, budget: int, episodes: int, out: Path,
             config: str, sets: dict[str, str] | None = None) -> list[dict]:
    from gtmbmf_ros.core.config import load_config
    from gtmbmf_ros.core.episodes import EVAL_SEED_OFFSET
    from gtmbmf_ros.core.trainer import Trainer, evaluate, parse_overrides

    over = {**parse_overrides([f"{k}={v}" for k, v in (sets or {}).items()]), "seed": seed, "total_steps": budget, "eval_every": 0, "checkpoint_every": 0}
    if method == "ddpg":
        over["algo"] = "ddpg"
    tr = Trainer(load_config(config, over), out, quiet=True)
    agent, plan = tr.agent, tr.session.episode_plan()
    train, ev = Clock(), Clock()
    rows = []
    while (ep := plan.next()) is not None:
        if ep.eval:                # eval_every 0: only the plan's closing evaluation, if any
            tr.run_episode(ep, lambda: False)
            continue
        train.start()
        tr.run_episode(ep, lambda: False)   # the trainer's own loop: act, ingest, update
        train.stop()
        ev.start()
        mean, std = evaluate(lambda o: agent.act(o, explore=False), tr.eval_env, episodes,
                             seed + EVAL_SEED_OFFSET, agent.start_episode)
        ev.stop()
        rows.append({"episode": agent.schedule.episode, "env_steps": agent.env_steps,
                     "train_wall_s": round(train.wall, 3), "train_cpu_s": round(train.cpu, 3),
                     "eval_wall_s": round(ev.wall, 3), "eval_return": mean, "eval_std": std,
                     "stage": agent.schedule.stage})
    return rows


def run_sac(seed: int, budget: int, episodes: int) -> list[dict]:
    import numpy as np
    import stable_baselines3 as sb3
    from stable_baselines3.common.callbacks import BaseCallback

    from gtmbmf_ros.core.episodes import EVAL_SEED_OFFSET
    from gtmbmf_ros.core.trainer import evaluate
    from gtmbmf_ros.envs import make_env

    train, ev = Clock(), Clock()
    rows: list[dict] = []

    class EvalEachEpisode(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.env = make_env(ENV, seed=seed + EVAL_SEED_OFFSET)

        def _on_training_start(self) -> None:
            train.start()

        def _on_step(self) -> bool:
            if not bool(np.asarray(self.locals["dones"]).any()):
                return True
            train.stop()
            ev.start()
            mean, std = evaluate(lambda o: self.model.predict(o, deterministic=True)[0],
                                 self.env, episodes, seed + EVAL_SEED_OFFSET)
            ev.stop()
            rows.append({"episode": len(rows) + 1, "env_steps": self.num_timesteps,
                         "train_wall_s": round(train.wall, 3),
                         "train_cpu_s": round(train.cpu, 3), "eval_wall_s": round(ev.wall, 3),
                         "eval_return": mean, "eval_std": std, "stage": 0})
            train.start()
            return True

    model = sb3.SAC("MlpPolicy", make_env(ENV, seed=seed), seed=seed, verbose=0, device="cpu",
                    **SAC_ZOO)
    model.learn(budget, callback=EvalEachEpisode())
    return rows


def one(method: str, seed: int, a: argparse.Namespace) -> dict:
    import torch
    torch.set_num_threads(1)   # as our runs (2 spinning threads on 2 shared cores: ~10x slower)
    if method == "sac":
        import stable_baselines3
        version = f"stable-baselines3 {stable_baselines3.__version__}"
        rows = run_sac(seed, a.budget, a.eval_episodes)
    else:
        version = "gtmbmf_ros"
        rows = run_ours(method, seed, a.budget, a.eval_episodes, a.out / f"{method}_s{seed}",
                        a.config, parse_variants(a.variants).get(method))
    first, sustained = crossings(rows)

    def at(r: dict | None, key: str):
        return None if r is None else r[key]

    return {"method": method, "seed": seed, "budget": a.budget,
            "sets": parse_variants(a.variants).get(method, {}),
            "eval_episodes": a.eval_episodes, "impl": version, "torch": torch.__version__,
            "first_wall_s": at(first, "train_wall_s"), "first_cpu_s": at(first, "train_cpu_s"),
            "first_env_steps": at(first, "env_steps"),
            "sustained_wall_s": at(sustained, "train_wall_s"),
            "sustained_cpu_s": at(sustained, "train_cpu_s"),
            "sustained_env_steps": at(sustained, "env_steps"),
            "train_wall_s": rows[-1]["train_wall_s"] if rows else None,
            "eval_wall_s": rows[-1]["eval_wall_s"] if rows else None, "evals": rows}


def stats(xs: list[float | None]) -> dict:
    """Median and spread over seeds; a seed that never crossed counts as infinitely late."""
    vals = sorted(math.inf if x is None else x for x in xs)
    if not vals:
        return {}
    n = len(vals)
    m = vals[n // 2] if n % 2 else (vals[n // 2 - 1] + vals[n // 2]) / 2

    def fin(v):
        return None if math.isinf(v) else round(v, 1)
    return {"median": fin(m), "min": fin(vals[0]), "max": fin(vals[-1]),
            "never": sum(math.isinf(v) for v in vals), "n": n}


def summarise(out: Path, methods: list[str]) -> dict:
    summary, lines = {}, [["method", "seed", "first_wall_s", "first_cpu_s", "first_env_steps",
                           "sustained_wall_s", "sustained_cpu_s", "sustained_env_steps"]]
    for m in methods:
        rs = [json.loads(p.read_text()) for p in sorted(out.glob(f"{m}_s*.json"))]
        if not rs:
            continue
        for r in rs:
            lines.append([m, r["seed"]] + [r[k] for k in lines[0][2:]])
        summary[m] = {"seeds": [r["seed"] for r in rs], "impl": rs[0]["impl"],
                      **{k: stats([r[k] for r in rs]) for k in lines[0][2:]}}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    with (out / "summary.csv").open("w", newline="") as f:
        csv.writer(f).writerows(lines)
    return summary


def fmt(s: dict) -> str:
    if not s:
        return "-"
    if s["min"] is None:
        return f"never ({s['n']} of {s['n']} seeds)"

    def v(x):
        return "never" if x is None else f"{x:g}"
    return f"{v(s['median'])} ({v(s['min'])}..{v(s['max'])}" + \
        (f"; {s['never']} never" if s["never"] else "") + ")"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--budget", type=int, default=4000, help="env steps per run")
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--config", default=str(REPO / "config" / "pendulum.yaml"))
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "wallclock")
    ap.add_argument("--variants", help='GT-Mb-Mf variants: "NAME:k=v,k=v;NAME2:..."')
    ap.add_argument("--one", nargs=2, metavar=("METHOD", "SEED"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    methods = a.methods.split(",")
    variants = parse_variants(a.variants)
    methods += [m for m in variants if m not in methods]
    bad = [m for m in methods if m not in METHODS and m not in variants]
    if bad:
        ap.error(f"unknown method(s) {bad}; known: {', '.join(METHODS)}")
    a.out.mkdir(parents=True, exist_ok=True)
    if a.one:                                     # one run, in this (fresh) process
        method, seed = a.one[0], int(a.one[1])
        result = one(method, seed, a)
        tmp = a.out / f".{method}_s{seed}.json.tmp"
        tmp.write_text(json.dumps(result, indent=1))
        tmp.replace(a.out / f"{method}_s{seed}.json")   # a killed run leaves no result
        return
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        for m in methods:
            path = a.out / f"{m}_s{seed}.json"
            if path.exists():
                print(f"{m} seed {seed}: done before, skipped", flush=True)
                continue
            cmd = [sys.executable, str(Path(__file__).resolve()), "--one", m, str(seed),
                   "--budget", str(a.budget), "--eval-episodes", str(a.eval_episodes),
                   "--config", a.config, "--out", str(a.out)] + \
                (["--variants", a.variants] if a.variants else [])
            subprocess.run(cmd, check=True)
            r = json.loads(path.read_text())
            print(f"{m} seed {seed}: first eval >= {THRESHOLD:.0f} after "
                  f"{r['first_wall_s']} s training wall ({r['first_cpu_s']} s CPU, "
                  f"{r['first_env_steps']} steps), sustained from {r['sustained_wall_s']} s "
                  f"({r['sustained_env_steps']} steps); {r['train_wall_s']} s training, "
                  f"{r['eval_wall_s']} s evaluating", flush=True)
    s = summarise(a.out, methods)
    print(f"\npendulum, {a.budget} env steps per run, eval after every episode x "
          f"{a.eval_episodes}; seconds of training (evaluation left out), median (min..max)")
    for m, v in s.items():
        print(f"{m:7s} seeds {v['seeds']} ({v['impl']}): first crossing wall "
              f"{fmt(v['first_wall_s'])} s, CPU {fmt(v['first_cpu_s'])} s, steps "
              f"{fmt(v['first_env_steps'])}; sustained wall {fmt(v['sustained_wall_s'])} s, "
              f"steps {fmt(v['sustained_env_steps'])}")
    for m in [m for m in s if m.startswith("gtmbmf")]:
        if "sac" not in s:
            break
        g, sac = s[m]["first_wall_s"]["median"], s["sac"]["first_wall_s"]["median"]
        ok = g is not None and (sac is None or g <= sac)
        print(f"target ({m}'s median wall-clock to -200 at most SB3 SAC's): "
              f"{'met' if ok else 'NOT met'} ({g} vs {sac} s)")
    print(f"results in {a.out}/ (per-run JSON, summary.json, summary.csv)")


if __name__ == "__main__":
    main()
