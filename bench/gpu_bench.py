"""CPU vs CUDA, side by side in one run: the planner at the shipped pendulum shapes (K 128,
H 10, plan_batch 64), a minibatch to the device, one env step's worth of updates in the
imitation and the model-free stages, and a short in-process training.

    .venv/bin/python bench/gpu_bench.py [--config config/pendulum.yaml] [--reps 20]
        [--updates 10] [--train-steps 400] [--cuda cuda:0] [--set NAME=VALUE ...]

On a machine without CUDA it prints the CPU timings, says that CUDA is not available and
exits 0.  The short training is the shipped config with one pre-training episode, so its
second episode is an imitation episode at H = 10 (about 100 s on one CPU core; on a GPU
machine the sim still runs on the CPU).  ``--train-steps 0`` skips it.  The minibatch rows
justify the replay design: indices are drawn on the host and the rows go over in one copy;
next to it, five per-field copies and a gather from a device-resident copy of the buffer.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from gtmbmf_ros.core.agent import Agent
from gtmbmf_ros.core.config import Config, load_config
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.core.schedule import FINETUNE, IMITATION
from gtmbmf_ros.core.seeding import seed_everything
from gtmbmf_ros.core.trainer import Trainer, env_spaces, parse_overrides


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def ms_per_call(fn: Callable[[], object], device: torch.device, reps: int) -> float:
    fn()                                   # warm-up: kernels, allocator, lazy optimiser state
    sync(device)
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    sync(device)
    return (time.perf_counter() - t0) / reps * 1000


def filled_agent(cfg: Config, device: torch.device, rows: int = 2000) -> Agent:
    """An agent on ``device`` whose buffer holds ``rows`` random-action env transitions."""
    from gtmbmf_ros.envs import make_env
    seed_everything(cfg.trainer.seed, cfg.trainer.threads)
    env = make_env(cfg.trainer.env_id, seed=cfg.trainer.seed)
    agent = Agent(*env_spaces(env), cfg, seed=cfg.trainer.seed, device=str(device))
    obs, _ = env.reset(seed=cfg.trainer.seed)
    for _ in range(rows):
        a = agent.random_action()
        nxt, r, term, trunc, _ = env.step(a)
        agent.observe(obs, a, float(r), nxt, bool(term), bool(trunc))
        obs = env.reset()[0] if term or trunc else nxt
    env.close()
    return agent


def component_ms(cfg: Config, device: torch.device, reps: int, updates: int) -> dict:
    agent = filled_agent(cfg, device)
    lc, pc, h = cfg.learn, cfg.planner, cfg.schedule.horizon
    rng = np.random.default_rng(0)
    buf = agent.buffer
    states = buf.sample(pc.plan_batch or lc.batch_size, rng, device).obs
    agent.schedule.set(stage=IMITATION, horizon=h)
    out = {"planner": ms_per_call(lambda: agent.plan(states), device, reps),
           "minibatch": ms_per_call(lambda: buf.sample(lc.batch_size, rng, device), device,
                                    reps * 10)}
    if device.type == "cuda":
        def per_field():
            idx = rng.integers(0, buf.size, size=lc.batch_size)
            return [torch.from_numpy(getattr(buf, n)[idx]).to(device)
                    for n in ("obs", "action", "reward", "next_obs", "terminated")]
        resident = {n: torch.from_numpy(getattr(buf, n)[:buf.size]).to(device)
                    for n in ("obs", "action", "reward", "next_obs", "terminated")}

        def gather():
            idx = torch.from_numpy(rng.integers(0, buf.size, size=lc.batch_size)).to(device)
            return [t[idx] for t in resident.values()]
        out["minibatch, 5 copies"] = ms_per_call(per_field, device, reps * 10)
        out["minibatch, resident"] = ms_per_call(gather, device, reps * 10)
    out["update, imitation"] = ms_per_call(agent.update, device, updates)
    agent.schedule.set(stage=FINETUNE, horizon=0)
    out["update, model-free"] = ms_per_call(agent.update, device, updates)
    return out


def training_s(config: str, overrides: dict, device: torch.device, steps: int) -> list[tuple]:
    """(stage, seconds) per episode of a short in-process training on ``device``."""
    with tempfile.TemporaryDirectory() as tmp:
        cfg = load_config(config, {**overrides, "device": str(device), "total_steps": steps,
                                   "pretrain_episodes": 1, "eval_every": 0,
                                   "checkpoint_every": 0})
        Trainer(cfg, Path(tmp), quiet=True).train()
        rows = read_csv(Path(tmp) / "episodes.csv")
    walls = [0.0] + [float(r["wall_s"]) for r in rows]
    return [(int(r["stage"]), walls[i + 1] - walls[i]) for i, r in enumerate(rows)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="config/pendulum.yaml")
    ap.add_argument("--reps", type=int, default=20, help="planner calls timed per device")
    ap.add_argument("--updates", type=int, default=10, help="agent.update() calls per stage")
    ap.add_argument("--train-steps", type=int, default=400)
    ap.add_argument("--cuda", default="cuda", help="which CUDA device to compare (cuda:N)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    args = ap.parse_args(argv)
    overrides = parse_overrides(args.set)
    cfg_for = lambda dev: load_config(args.config, {**overrides, "device": str(dev)})  # noqa
    devices = [torch.device("cpu")]
    if torch.cuda.is_available():
        devices.append(torch.device(args.cuda))
        name = torch.cuda.get_device_name(devices[1])
    c = cfg_for("cpu")
    print(f"{args.config}: K {c.planner.num_samples}, H {c.schedule.horizon}, plan_batch "
          f"{c.planner.plan_batch}, batch {c.learn.batch_size}, UTD {c.learn.updates_per_step}, "
          f"torch {torch.__version__}, CPU threads {c.trainer.threads}")
    if len(devices) == 1:
        print("CUDA is not available on this machine (torch.cuda.is_available() is False): "
              "CPU timings only")
    else:
        print(f"CUDA device: {devices[1]} ({name})")
    results = {str(d): component_ms(cfg_for(d), d, args.reps, args.updates) for d in devices}
    names = list(dict.fromkeys(k for r in results.values() for k in r))
    head = f"{'ms per call':24s}" + "".join(f"{str(d):>12s}" for d in devices)
    print("\n" + head + ("    cpu/cuda" if len(devices) > 1 else ""))
    for n in names:
        vals = [results[str(d)].get(n) for d in devices]
        row = f"{n:24s}" + "".join(f"{v:12.3f}" if v is not None else f"{'':12s}" for v in vals)
        if len(devices) > 1 and None not in vals:
            row += f"{vals[0] / vals[1]:11.1f}x"
        print(row)
    if args.train_steps:
        print(f"\nshort training ({args.train_steps} env steps, 1 pre-training episode): "
              "seconds per episode")
        runs = {str(d): training_s(args.config, overrides, d, args.train_steps)
                for d in devices}
        for i, (stage, _) in enumerate(runs["cpu"]):
            secs = [runs[str(d)][i][1] for d in devices]
            row = f"  episode {i} (stage {stage})    " + "".join(f"{s:10.1f} s" for s in secs)
            if len(secs) > 1 and secs[1] > 0:
                row += f"   {secs[0] / secs[1]:.1f}x"
            print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
