"""Issue 17 item 1's peers: SB3 SAC and TD3 on LunarLanderContinuous with rl-zoo's settings.

    .venv/bin/pip install stable-baselines3==2.9.2 torch==2.13.0   # pin torch: no CUDA pull
    .venv/bin/python bench/sb3_lunar.py --algos SAC,TD3 --seeds 5 [--seed-from 0] \
        [--budget 200000] [--eval-every 2500] [--out runs/sb3_lunar]

rl-baselines3-zoo's hyperparams/{sac,td3}.yml, LunarLanderContinuous entries (gymnasium 1.x
has only v3 of the lander; the zoo's entries are for v2, the same task). SAC's learning rate
falls linearly over the zoo's 500k steps (``lin_7.3e-4``), so a 200k run ends where the zoo's
run is at 200k, not at 0. Evaluation as ours (docs/results.md): the mean of 10 deterministic
episodes on a separate env whose resets use the trainer's eval seeds (seed + 1e6 + i), here
every ``--eval-every`` env steps. Prints env steps to an eval >= 200 (solved) and the last
eval at or before 50k / 100k / 200k.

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
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median  # noqa: E402

from gtmbmf_ros.core.episodes import EVAL_SEED_OFFSET  # noqa: E402
from gtmbmf_ros.core.trainer import evaluate  # noqa: E402
from gtmbmf_ros.envs import make_env  # noqa: E402

ENV = "LunarLanderContinuous-v3"
SOLVED = 200.0
MARKS = (50_000, 100_000, 200_000)
# rl-baselines3-zoo hyperparams/sac.yml and td3.yml, LunarLanderContinuous-v2
ZOO = {
    "SAC": dict(n_timesteps=500_000, batch_size=256, learning_rate=("lin", 7.3e-4),
                buffer_size=1_000_000, ent_coef="auto", gamma=0.99, tau=0.01, train_freq=1,
                gradient_steps=1, learning_starts=10_000, net_arch=[400, 300]),
    "TD3": dict(n_timesteps=300_000, gamma=0.98, buffer_size=200_000, learning_starts=10_000,
                noise=0.1, gradient_steps=-1, train_freq=(1, "episode"), learning_rate=1e-3,
                net_arch=[400, 300]),
}


def make_model(algo: str, seed: int, env):
    import stable_baselines3 as sb3
    from stable_baselines3.common.noise import NormalActionNoise

    hp = dict(ZOO[algo])
    hp.pop("n_timesteps")
    kw = {"policy_kwargs": {"net_arch": hp.pop("net_arch")}}
    if "noise" in hp:
        n = env.action_space.shape[0]
        kw["action_noise"] = NormalActionNoise(np.zeros(n), hp.pop("noise") * np.ones(n))
    lr = hp.pop("learning_rate")
    if isinstance(lr, tuple):      # the zoo's lin_X: X * progress_remaining
        start = lr[1]
        lr = lambda progress: start * progress   # noqa: E731
    return getattr(sb3, algo)("MlpPolicy", env, seed=seed, verbose=0, device="cpu",
                              learning_rate=lr, **hp, **kw)


def run_seed(algo: str, seed: int, budget: int, eval_every: int, save_every: int,
             out: Path) -> list[tuple[int, float]]:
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
    env, eval_env = make_env(ENV, seed=seed), make_env(ENV, seed=seed + EVAL_SEED_OFFSET)
    if (out / "model.zip").exists():
        model = getattr(sb3, algo).load(out / "model.zip", env=env, device="cpu")
        model.load_replay_buffer(out / "replay_buffer.pkl")
        rows = [r for r in rows if r[0] <= model.num_timesteps]    # evals after the save
    else:
        model, rows = make_model(algo, seed, env), []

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
            if n % eval_every == 0:
                pol = lambda o: self.model.predict(o, deterministic=True)[0]   # noqa: E731
                mean, _ = evaluate(pol, eval_env, 10, seed + EVAL_SEED_OFFSET)
                rows.append((n, mean))
                print(f"SB3 {algo} seed {seed} @{n}: eval {mean:.1f}", flush=True)
            if n % save_every == 0 or n >= budget:
                write_evals()
                self.model.save(out / "model.zip")
                self.model.save_replay_buffer(out / "replay_buffer.pkl")
            return n < budget

    # total = the zoo's n_timesteps, so SAC's linear learning rate follows the zoo's schedule
    model.learn(ZOO[algo]["n_timesteps"] - model.num_timesteps, callback=Hooks(),
                reset_num_timesteps=False)
    write_evals()
    (out / "done.json").write_text(json.dumps({"algo": algo, "seed": seed, "budget": budget}))
    (out / "replay_buffer.pkl").unlink(missing_ok=True)      # hundreds of MB; the model stays
    return rows


def summary(algo: str, seed: int, rows: list[tuple[int, float]]) -> tuple[float, list]:
    hit = next((s for s, r in rows if r >= SOLVED), None)
    at = [next((r for s, r in reversed(rows) if s <= m), float("nan")) for m in MARKS]
    print(f"SB3 {algo} seed {seed}: steps to {SOLVED:g}: {hit}, "
          + ", ".join(f"@{m // 1000}k: {v:.1f}" for m, v in zip(MARKS, at)), flush=True)
    return (hit if hit is not None else float("inf")), at


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--algos", default="SAC,TD3")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--seed-from", type=int, default=0)
    ap.add_argument("--budget", type=int, default=200_000)
    ap.add_argument("--eval-every", type=int, default=2_500)
    ap.add_argument("--save-every", type=int, default=10_000)
    ap.add_argument("--out", default="runs/sb3_lunar")
    args = ap.parse_args()
    torch.set_num_threads(1)     # as our runs (bench/sb3_compare.py says why)
    for algo in args.algos.split(","):
        hits, marks = [], []
        for seed in range(args.seed_from, args.seed_from + args.seeds):
            rows = run_seed(algo, seed, args.budget, args.eval_every, args.save_every,
                            Path(args.out) / f"{algo.lower()}_s{seed}")
            hit, at = summary(algo, seed, rows)
            hits.append(hit)
            marks.append(at)
        print(f"SB3 {algo}: median steps to {SOLVED:g} {median(hits)}, median return "
              + ", ".join(f"@{m // 1000}k: {np.median([a[i] for a in marks]):.1f}"
                          for i, m in enumerate(MARKS)), flush=True)


if __name__ == "__main__":
    main()
