"""SB3 SAC and TD3 with rl-zoo's settings, evaluated as our runs: the peers of issue 17's
LunarLanderContinuous (item 1) and HalfCheetah (items 2 and 5).

    .venv/bin/pip install stable-baselines3==2.9.2 torch==2.13.0   # pin torch: no CUDA pull
    .venv/bin/python bench/sb3_zoo.py --task lunar_lander --algos SAC,TD3 --seeds 5 \
        [--seed-from 0] [--budget 200000] [--out runs/sb3_lunar_lander]
    .venv/bin/python bench/sb3_zoo.py --task half_cheetah --algos SAC --seeds 3 --budget 100000

rl-baselines3-zoo's hyperparams/{sac,td3}.yml. LunarLanderContinuous: its v2 entries (gymnasium
1.x has only v3 of the lander, the same task); SAC's learning rate falls linearly over the
zoo's 500k steps (``lin_7.3e-4``), so a 200k run ends where the zoo's run is at 200k, not at
0. HalfCheetah: the zoo's MuJoCo entries (HalfCheetah-v4; v5 is the same task with fixed
bugs): SB3's defaults with 10k random steps first, TD3 with [400, 300] and lr 1e-3.
Evaluation as ours (docs/results.md): the mean of deterministic episodes on a separate env
whose resets use the trainer's eval seeds (seed + 1e6 + i), as many and as often as the
task's bench config evaluates (lander: 10 every 2,500 steps; HalfCheetah: 5 every 5,000).
Prints env steps to the task's threshold and the last eval at or before each mark.

Resumable: each seed's directory holds ``evals.csv`` and, every ``--save-every`` steps, the
model and its replay buffer; running the command again continues an unfinished seed from the
last save (a fresh env episode, so a resumed run is not bit-identical to an uninterrupted
one) and skips a finished one (``done.json``).
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median, note_machine  # noqa: E402

from gtmbmf_ros.core.episodes import EVAL_SEED_OFFSET  # noqa: E402
from gtmbmf_ros.core.trainer import evaluate  # noqa: E402
from gtmbmf_ros.envs import make_env  # noqa: E402

@dataclass(frozen=True)
class Task:
    env_id: str
    threshold: float                 # "solved" (lander), the target (HalfCheetah)
    marks: tuple[int, ...]           # env steps at which the last eval is read
    eval_every: int
    eval_episodes: int
    zoo: dict                        # algo -> the zoo's hyperparameters


# SB3's defaults that the zoo's MuJoCo SAC entry leaves as they are
_MUJOCO_SAC = dict(n_timesteps=1_000_000, learning_starts=10_000)
TASKS = {
    "lunar_lander": Task("LunarLanderContinuous-v3", 200.0, (50_000, 100_000, 200_000), 2_500,
                         10, {
        "SAC": dict(n_timesteps=500_000, batch_size=256, learning_rate=("lin", 7.3e-4),
                    buffer_size=1_000_000, ent_coef="auto", gamma=0.99, tau=0.01,
                    train_freq=1, gradient_steps=1, learning_starts=10_000,
                    net_arch=[400, 300]),
        "TD3": dict(n_timesteps=300_000, gamma=0.98, buffer_size=200_000,
                    learning_starts=10_000, noise=0.1, gradient_steps=-1,
                    train_freq=(1, "episode"), learning_rate=1e-3, net_arch=[400, 300]),
    }),
    "half_cheetah": Task("HalfCheetah-v5", 3500.0, (25_000, 50_000, 100_000), 5_000, 5, {
        "SAC": dict(_MUJOCO_SAC),
        "TD3": dict(n_timesteps=1_000_000, learning_starts=10_000, noise=0.1, train_freq=1,
                    gradient_steps=1, learning_rate=1e-3, batch_size=256,
                    net_arch=[400, 300]),
    }),
}

def make_model(task: Task, algo: str, seed: int, env):
    import stable_baselines3 as sb3
    from stable_baselines3.common.noise import NormalActionNoise

    hp = dict(task.zoo[algo])
    hp.pop("n_timesteps")
    kw = {"policy_kwargs": {"net_arch": hp.pop("net_arch")}} if "net_arch" in hp else {}
    if "noise" in hp:
        n = env.action_space.shape[0]
        kw["action_noise"] = NormalActionNoise(np.zeros(n), hp.pop("noise") * np.ones(n))
    lr = hp.get("learning_rate")
    if isinstance(lr, tuple):      # the zoo's lin_X: X * progress_remaining
        start = lr[1]
        hp["learning_rate"] = lambda progress: start * progress   # noqa: E731
    return getattr(sb3, algo)("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **hp, **kw)


def run_seed(task: Task, algo: str, seed: int, budget: int, save_every: int, out: Path) -> list[tuple[int, float]]:
    """Train one seed to ``budget`` env steps (resuming a saved one); its evals."""
    import stable_baselines3 as sb3
    from stable_baselines3.common.callbacks import BaseCallback

    out.mkdir(parents=True, exist_ok=True)
    evals_path = out / "evals.csv"
    rows: list[tuple[int, float]] = []
    if evals_path.exists():
        rows = [(int(r["env_steps"]), float(r["eval_return"]))
                for r in csv.DictReader(evals_path.open())]
    if (out / "done.json").exists():
        return rows
    note_machine(out)
    env = make_env(task.env_id, seed=seed)
    eval_env = make_env(task.env_id, seed=seed + EVAL_SEED_OFFSET)
    if (out / "model.zip").exists():
        model = getattr(sb3, algo).load(out / "model.zip", env=env, device="cpu")
        model.load_replay_buffer(out / "replay_buffer.pkl")
        rows = [r for r in rows if r[0] <= model.num_timesteps]    # evals after the save
    else:
        model, rows = make_model(task, algo, seed, env), []

    def write_evals() -> None:
        tmp = evals_path.with_suffix(".tmp")
        with tmp.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["env_steps", "eval_return"])
            w.writerows(rows)
        tmp.replace(evals_path)

    class Hooks(BaseCallback):
        def _on_step(self) -> bool:
            n = self.num_timesteps
            if n % task.eval_every == 0:
                pol = lambda o: self.model.predict(o, deterministic=True)[0]   # noqa: E731
                mean, _ = evaluate(pol, eval_env, task.eval_episodes, seed + EVAL_SEED_OFFSET)
                rows.append((n, mean))
                print(f"SB3 {algo} seed {seed} @{n}: eval {mean:.1f}", flush=True)
            if n % save_every == 0 or n >= budget:
                write_evals()
                self.model.save(out / "model.zip")
                self.model.save_replay_buffer(out / "replay_buffer.pkl")
            return n < budget

    # total = the zoo's n_timesteps, so SAC's linear learning rate follows the zoo's schedule
    model.learn(task.zoo[algo]["n_timesteps"] - model.num_timesteps, callback=Hooks(),
                reset_num_timesteps=False)
    write_evals()
    (out / "done.json").write_text(json.dumps({"algo": algo, "seed": seed, "budget": budget}))
    (out / "replay_buffer.pkl").unlink(missing_ok=True)      # hundreds of MB; the model stays
    return rows


def summary(task: Task, algo: str, seed: int, rows: list[tuple[int, float]]) -> tuple[float, list]:
    hit = next((s for s, r in rows if r >= task.threshold), None)
    last = rows[-1][0] if rows else 0       # a mark the run has not reached reads nan
    at = [next((r for s, r in reversed(rows) if s <= m), float("nan")) if m <= last
          else float("nan") for m in task.marks]
    print(f"SB3 {algo} seed {seed}: steps to {task.threshold:g}: {hit}, "
          + ", ".join(f"@{m // 1000}k: {v:.1f}" for m, v in zip(task.marks, at)), flush=True)
    return (hit if hit is not None else float("inf")), at


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", choices=TASKS, default="lunar_lander")
    ap.add_argument("--algos", default="SAC,TD3")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--seed-from", type=int, default=0)
    ap.add_argument("--budget", type=int, help="env steps (default: the task's last mark)")
    ap.add_argument("--eval-every", type=int, help="env steps between evaluations (default: "
                    "the task's, as its bench config evaluates)")
    ap.add_argument("--save-every", type=int, default=10_000)
    ap.add_argument("--out", help="default: runs/sb3_<task>")
    args = ap.parse_args()
    task = TASKS[args.task]
    if args.eval_every:
        task = replace(task, eval_every=args.eval_every)
    budget = args.budget or task.marks[-1]
    out = Path(args.out or f"runs/sb3_{args.task}")
    torch.set_num_threads(1)     # as our runs (bench/sb3_compare.py says why)
    for algo in args.algos.split(","):
        hits, marks = [], []
        for seed in range(args.seed_from, args.seed_from + args.seeds):
            rows = run_seed(task, algo, seed, budget, args.save_every,
                            out / f"{algo.lower()}_s{seed}")
            hit, at = summary(task, algo, seed, rows)
            hits.append(hit)
            marks.append(at)
        print(f"SB3 {algo}: median steps to {task.threshold:g} {median(hits)}, median return "
              + ", ".join(f"@{m // 1000}k: {np.median([a[i] for a in marks]):.1f}"
                          for i, m in enumerate(task.marks)), flush=True)


if __name__ == "__main__":
    main()
