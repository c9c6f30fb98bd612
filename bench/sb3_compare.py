"""Issue-5 peer comparison and speed figures against Stable-Baselines3 (bench-only dependency).

    .venv/bin/pip install stable-baselines3==2.9.2 torch==2.13.0   # pin torch: no CUDA pull
    .venv/bin/python bench/sb3_compare.py --learn --seeds 3 --budget 20000 [--first-seed 1]
    .venv/bin/python bench/sb3_compare.py --speed

--learn: SB3 TD3 / SAC / DDPG on our MuJoCo pendulum with rl-zoo's Pendulum hyperparameters,
evaluated exactly like our runs (10 deterministic episodes every 1,000 steps, the trainer's
eval seeds); prints steps to eval >= -200 and the return at 3k/10k/20k.
--speed: env steps/s in the model-free stage, ours (algo=ddpg) vs SB3 DDPG with the same
networks, batch and one gradient step per env step (target >= 1.2x); the MPC labelling cost of
one imitation update vs one DDPG update (target <= 2x); planner ms for K up to 1000.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median  # noqa: E402
from final_eval import SEED_BASE, sem  # noqa: E402

from gtmbmf_ros.core.agent import Agent  # noqa: E402
from gtmbmf_ros.core.config import load_config  # noqa: E402
from gtmbmf_ros.core.episodes import EVAL_SEED_OFFSET  # noqa: E402
from gtmbmf_ros.core.trainer import env_spaces, episode_returns, evaluate  # noqa: E402
from gtmbmf_ros.envs import make_env  # noqa: E402

ENV = "gtmbmf/MujocoPendulum-v0"
# rl-baselines3-zoo hyperparams/*.yml, Pendulum entries
ZOO = {
    "TD3": dict(gamma=0.98, buffer_size=200_000, learning_starts=10_000, noise=0.1,
                train_freq=1, gradient_steps=1, learning_rate=1e-3, net_arch=[400, 300]),
    "DDPG": dict(gamma=0.98, buffer_size=200_000, learning_starts=10_000, noise=0.1,
                 train_freq=1, gradient_steps=1, learning_rate=1e-3, net_arch=[400, 300]),
    "SAC": dict(learning_rate=1e-3),
}


def make_sb3(algo: str, seed: int, env, **over):
    import stable_baselines3 as sb3
    from stable_baselines3.common.noise import NormalActionNoise

    hp = {**ZOO[algo], **over}
    kw = {}
    if "noise" in hp:
        kw["action_noise"] = NormalActionNoise(np.zeros(1), hp.pop("noise") * np.ones(1))
    if "net_arch" in hp:
        kw["policy_kwargs"] = {"net_arch": hp.pop("net_arch")}
    return getattr(sb3, algo)("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **hp, **kw)


def learn(seeds: range, budget: int, algos: list[str], final_episodes: int = 100) -> None:
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)     # as our runs; 2 spinning intra-op threads on 2 shared cores
    #                              slowed SB3 about 10x

    class Eval(BaseCallback):
        def __init__(self, env, seed):
            super().__init__()
            self.env, self.seed, self.rows = env, seed, []

        def _on_step(self) -> bool:
            if self.num_timesteps % 1000 == 0:
                pol = lambda o: self.model.predict(o, deterministic=True)[0]   # noqa: E731
                mean, _ = evaluate(pol, self.env, 10, self.seed + EVAL_SEED_OFFSET)
                self.rows.append((self.num_timesteps, mean))
            return True

    for algo in algos:
        hits, at = [], {3000: [], 10_000: [], 20_000: []}
        for seed in seeds:
            torch.manual_seed(seed)
            cb = Eval(make_env(ENV, seed=seed + EVAL_SEED_OFFSET), seed)
            model = make_sb3(algo, seed, make_env(ENV, seed=seed))
            model.learn(budget, callback=cb)
            if final_episodes:     # the same shared start states as bench/final_eval.py
                rets = np.asarray(episode_returns(
                    lambda o: model.predict(o, deterministic=True)[0],
                    make_env(ENV, seed=SEED_BASE), final_episodes, SEED_BASE))
                print(f"SB3 {algo} seed {seed} final policy on {final_episodes} shared starts: "
                      f"{rets.mean():.1f} +- {sem(rets):.1f} (sem)", flush=True)
            hit = next((s for s, r in cb.rows if r >= -200), None)
            hits.append(hit if hit is not None else float("inf"))
            for b in at:
                vals = [r for s, r in cb.rows if s <= b]
                at[b].append(vals[-1] if vals else float("nan"))
            print(f"SB3 {algo} seed {seed}: steps to -200: {hit}, "
                  + ", ".join(f"@{b}: {v[-1]:.0f}" for b, v in at.items()), flush=True)
        print(f"SB3 {algo}: median steps to -200 {median(hits)}, median return "
              + ", ".join(f"@{b}: {np.median(v):.0f}" for b, v in at.items()), flush=True)


def our_steps_per_s(cfg, steps: int) -> float:
    env = make_env(ENV, seed=0)
    agent = Agent(*env_spaces(env), cfg, seed=0)
    obs, _ = env.reset(seed=0)
    t0, n = None, 0
    for i in range(steps):
        if i == cfg.learn.learning_starts:
            t0, n = time.perf_counter(), 0
        a = agent.act(obs)
        nxt, r, term, trunc, _ = env.step(a)
        agent.observe(obs, a, r, nxt, term, trunc)
        agent.update()
        n += 1
        obs = env.reset()[0] if term or trunc else nxt
    return n / (time.perf_counter() - t0)


def sb3_steps_per_s(steps: int, learning_starts: int, batch: int, hidden: list) -> float:
    env = make_env(ENV, seed=0)
    model = make_sb3("DDPG", 0, env, learning_starts=learning_starts, batch_size=batch,
                     net_arch=hidden, buffer_size=steps + 1)
    model.learn(learning_starts)
    t0 = time.perf_counter()
    model.learn(steps - learning_starts, reset_num_timesteps=False)
    return (steps - learning_starts) / (time.perf_counter() - t0)


def update_cost(cfg, stage: int, reps: int = 50) -> float:
    """Seconds per actor-critic update with the schedule forced into ``stage``."""
    env = make_env(ENV, seed=0)
    agent = Agent(*env_spaces(env), cfg, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        o = env.observation_space.sample()
        agent.buffer.add(o, rng.uniform(-2, 2, 1), -1.0, o, False, False)
    agent.schedule.set(stage=stage, horizon=cfg.schedule.horizon if stage == 2 else 0)
    agent._actor_critic_step()
    t0 = time.perf_counter()
    for _ in range(reps):
        agent._actor_critic_step()
    return (time.perf_counter() - t0) / reps


def speed() -> None:
    torch.set_num_threads(1)
    # one gradient step per env step on both sides (the shipped pendulum config uses UTD 4)
    cfg = load_config("config/pendulum.yaml", {"algo": "ddpg", "learning_starts": 1000,
                                               "random_steps": 1000, "updates_per_step": 1})
    steps, hidden, batch = 4000, cfg.model.actor_hidden, cfg.learn.batch_size
    ours = our_steps_per_s(cfg, steps)
    theirs = sb3_steps_per_s(steps, 1000, batch, hidden)
    print(f"model-free stage, nets {hidden}, batch {batch}, 1 update/step, 1 thread:")
    print(f"  ours {ours:7.1f} steps/s   SB3 DDPG {theirs:7.1f} steps/s   "
          f"ratio {ours / theirs:.2f} (target >= 1.2)")
    for label, over in (("paper defaults", {"num_samples": 20, "horizon": 5,
                                            "plan_sampling": "uniform"}),
                        ("shipped pendulum config", {}),
                        ("pendulum config at K 64 (shipped in sessions 1-4)", {"num_samples": 64})):
        gt = load_config("config/pendulum.yaml", over)
        imit, dpg = update_cost(gt, 2), update_cost(gt, 3)
        print(f"one imitation update, {label} (K={gt.planner.num_samples}, "
              f"H={gt.schedule.horizon}, {gt.planner.plan_sampling}, plan_batch="
              f"{gt.planner.plan_batch or gt.learn.batch_size}): {imit * 1e3:.2f} ms; one DDPG "
              f"update: {dpg * 1e3:.2f} ms; ratio {imit / dpg:.2f} (target <= 2)")
    from core_bench import planner_ms
    for k in (20, 100, 1000):
        print(f"planner K={k:5d} H=5 batch 64: {planner_ms(k):8.2f} ms")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--learn", action="store_true")
    ap.add_argument("--speed", action="store_true")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=0, help="run seeds first..first+seeds-1")
    ap.add_argument("--final-episodes", type=int, default=100,
                    help="final policy on this many shared starts (bench/final_eval.py's; 0: off)")
    ap.add_argument("--budget", type=int, default=20_000)
    ap.add_argument("--algos", default=",".join(ZOO), help="subset of " + ",".join(ZOO))
    args = ap.parse_args()
    if args.speed or not args.learn:
        speed()
    if args.learn:
        learn(range(args.first_seed, args.first_seed + args.seeds), args.budget,
              args.algos.split(","), args.final_episodes)


if __name__ == "__main__":
    main()
