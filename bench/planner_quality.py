"""Issue-17 bench: label quality of random shooting, CEM and MPPI at equal model evaluations.

    nice -n 19 .venv/bin/python bench/planner_quality.py [--run runs/bench_planner_agent]
        [--train-steps 800] [--horizons 10,5,2] [--k 128] [--ref-k 16384] [--states 32]
        [--reps 2] [--planners random,cem:4,cem:8,mppi:2,mppi:4,mppi:8,mppi:4:0.25]
        [--config config/pendulum.yaml]

On a trained agent (``--run``'s checkpoint.pt; trained here first with ``--config``, the
shipped pendulum config unless named, for ``--train-steps`` env steps if there is none) and
``--states`` start states drawn from its replay buffer (what imitation labels), every planner
labels the states with the same K scored sequences per state (``cem:4``: 4 rounds of K/4;
``cem:4:0.25``: elite fraction 0.25 instead of the config's), under that config's
sampling and score (sum gamma^t r_hat + gamma^H Q'(s_H, mu'(s_H))). The yardstick is the
best of a very large random-shooting search (``--ref-k`` sequences per state, the shipped
sampling) of the same score. Two gaps to it, in score units (mean over states and reps,
smaller is better, below 0: better than the large search):

* ``seq gap``: reference best - the score of the sequence the planner picked;
* ``action gap``: reference best - the best score of any sequence that starts with the
  planner's first action (the label): its own sequence, or the reference's sequences with
  their first action replaced by it. What the actor is taught is the first action only.

``--act-episodes N`` also acts with each planner (as ``algo: mpc`` does: one planner call
per env step, cem/mppi both warm-started from the previous step's shifted plan and cold) for N
seeded episodes at the agent's live H (or ``--act-horizon``) and K, and prints the
returns: the model and value's quality as a controller, not a training run.

``vs RS`` is the share of (state, rep) pairs whose action gap is below / above random
shooting's on the same state and rep (the rest tie). Machine load does not enter: nothing is
timed.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gtmbmf_ros.core.agent import Agent  # noqa: E402
from gtmbmf_ros.core.checkpoint import load_checkpoint  # noqa: E402
from gtmbmf_ros.core.config import from_dict  # noqa: E402
from gtmbmf_ros.core.networks import StateValue  # noqa: E402
from gtmbmf_ros.core.planner import (PlannerSettings, first_sequences, plan,  # noqa: E402
                                     score_sequences)
from gtmbmf_ros.core.trainer import env_spaces, episode_returns  # noqa: E402
from gtmbmf_ros.envs import make_env  # noqa: E402

CONFIG = ROOT / "config" / "pendulum.yaml"


def trained_agent(run: Path, train_steps: int, config: Path = CONFIG) -> Agent:
    ckpt = run / "checkpoint.pt"
    if not ckpt.exists():
        print(f"training {run} ({train_steps} env steps, {config})", flush=True)
        subprocess.run([sys.executable, "-m", "gtmbmf_ros.core.trainer", "--quiet",
                        "--config", str(config), "--out", str(run),
                        "--set", f"total_steps={train_steps}", "--set", "eval_every=0"],
                       check=True, cwd=ROOT)
    payload = load_checkpoint(ckpt)
    cfg = from_dict(payload["config"])
    env = make_env(cfg.trainer.env_id, seed=0)
    agent = Agent(*env_spaces(env), cfg, seed=cfg.trainer.seed, device="cpu")
    agent.load_state_dict(payload["agent"])
    return agent


def parse_planner(text: str, elite_frac: float) -> tuple[str, int, float]:
    """``method[:rounds[:elite_frac]]``."""
    method, rounds, frac = (text.split(":") + ["", ""])[:3]
    return method, int(rounds or 1), float(frac or elite_frac)


def label(p: tuple[str, int, float], elite_frac: float) -> str:
    if p[0] == "random":
        return "random"
    return f"{p[0]}:{p[1]}" + (f" e{p[2]:g}" if p[2] != elite_frac else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", default=str(ROOT / "runs" / "bench_planner_agent"))
    ap.add_argument("--train-steps", type=int, default=800)
    ap.add_argument("--horizons", default="10,5,2")
    ap.add_argument("--k", type=int, default=128)
    ap.add_argument("--ref-k", type=int, default=16384)
    ap.add_argument("--states", type=int, default=24)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--planners", default="random,cem:4,cem:8,mppi:2,mppi:4,mppi:8,mppi:4:0.25")
    ap.add_argument("--act-episodes", type=int, default=0)
    ap.add_argument("--act-planners", default="random,cem:4,mppi:4,mppi:8")
    ap.add_argument("--act-horizon", type=int, default=None,
                    help="H to act at (default: the agent's own; an agent past imitation "
                         "is at H 0, which acts with mu)")
    ap.add_argument("--config", default=str(CONFIG),
                    help="the config a missing --run is trained with")
    args = ap.parse_args()
    torch.set_num_threads(1)
    agent = trained_agent(Path(args.run), args.train_steps, Path(args.config))
    pc = agent.cfg.planner
    print(f"agent: {args.run}, {agent.env_steps} env steps; K {args.k}, reference K "
          f"{args.ref_k}, {args.states} buffer states x {args.reps} reps; sampling "
          f"{pc.plan_sampling}, elite_frac {pc.plan_elite_frac}, temperature "
          f"{pc.plan_temperature}, std {pc.plan_std}, min_std {pc.plan_min_std}", flush=True)
    rng = torch.Generator().manual_seed(0)
    idx = torch.randint(len(agent.buffer), (args.states,), generator=rng)
    states = torch.as_tensor(agent.buffer.obs[idx.numpy()], dtype=torch.float32)
    value = StateValue(agent.actor_t, agent.critic_t)
    planners = [parse_planner(p, pc.plan_elite_frac) for p in args.planners.split(",")]
    rows = []
    print(f"{'H':>3} {'planner':<13} {'evals/state':>11} {'seq gap':>16} {'action gap':>16} "
          f"{'vs RS':>9}", flush=True)
    for horizon in (int(h) for h in args.horizons.split(",")):
        base = PlannerSettings.from_config(agent.cfg, horizon, agent.low, agent.high)
        gaps = {p: ([], []) for p in planners}
        ref_stats = []
        for rep in range(args.reps):
            gen = torch.Generator().manual_seed(1000 + rep)
            ref_st = PlannerSettings(**{**base.__dict__, "num_samples": args.ref_k})
            ref_seqs = first_sequences(states, ref_st, args.ref_k, agent.model, agent.actor,
                                       agent.actor_t, agent.low, agent.high, gen)
            ref_scores = score_sequences(states, ref_seqs, agent.model, base.gamma, value)
            ref_best = ref_scores.amax(1)
            ref_stats.append((float(ref_best.mean()), float(ref_scores.std(1).mean())))
            for method, rounds, frac in planners:
                st = PlannerSettings(**{**base.__dict__, "num_samples": args.k,
                                        "method": method, "iterations": rounds,
                                        "elite_frac": frac})
                out = plan(states, st, agent.model, agent.actor, agent.actor_t,
                           agent.critic_t, torch.Generator().manual_seed(rep))
                swapped = ref_seqs.clone()
                swapped[:, :, 0] = out.action.unsqueeze(1)
                cond = score_sequences(states, swapped, agent.model, base.gamma, value).amax(1)
                key = (method, rounds, frac)
                gaps[key][0].append(ref_best - out.best_score)
                gaps[key][1].append(ref_best - torch.maximum(cond, out.best_score))
        print(f"H {horizon}: the reference's best score {np.mean([r[0] for r in ref_stats]):.2f}"
              f" (mean over states); its {args.ref_k} scores' std per state "
              f"{np.mean([r[1] for r in ref_stats]):.2f}", flush=True)
        rs = next((p for p in planners if p[0] == "random"), None)
        rs_action = torch.cat(gaps[rs][1]) if rs else None
        for p in planners:
            seq, act = torch.cat(gaps[p][0]), torch.cat(gaps[p][1])
            beats = "" if rs_action is None or p == rs else \
                (f"{float((act < rs_action - 1e-6).float().mean()):.0%} / "
                 f"{float((act > rs_action + 1e-6).float().mean()):.0%}")
            name = label(p, pc.plan_elite_frac)
            sem = lambda x: float(x.std()) / len(x) ** 0.5  # noqa: E731
            row = (horizon, name, args.k, float(seq.mean()), sem(seq), float(act.mean()),
                   sem(act), beats)
            rows.append(row)
            print(f"{horizon:>3} {name:<13} {args.k:>11} {row[3]:>9.3f} ±{row[4]:>5.3f} "
                  f"{row[5]:>9.3f} ±{row[6]:>5.3f} {beats:>9}", flush=True)
    print("\nmarkdown:\n| H | planner | model evals / state | seq gap | action gap | "
          "better / worse than RS |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} x H | {r[3]:.3f} ± {r[4]:.3f} | "
              f"{r[5]:.3f} ± {r[6]:.3f} | {r[7] or '-'} |")
    if args.act_episodes:
        acting = [parse_planner(p, pc.plan_elite_frac) for p in args.act_planners.split(",")]
        if args.act_horizon is not None:
            agent.schedule.state.horizon = args.act_horizon
        act_with_planner(agent, acting, args.k, args.act_episodes)


def act_with_planner(agent: Agent, planners: list[tuple[str, int, float]], k: int,
                     episodes: int) -> None:
    """Returns of planner-driven episodes (seeds 0..episodes-1), warm and cold for cem/mppi."""
    pc = agent.cfg.planner
    env = make_env(agent.cfg.trainer.env_id, seed=0)
    print(f"\nacting with the planner at H {agent.schedule.horizon}, K {k}, {episodes} "
          "episodes (seeds 0..): mean return ± sem", flush=True)
    print("| planner | warm start | return |\n|---|---|---|")
    for method, rounds, frac in planners:
        for warm in ((False,) if method == "random" else (True, False)):
            pc.planner, pc.plan_iterations, pc.plan_elite_frac = method, rounds, frac
            pc.num_samples, pc.plan_warm_start = k, warm
            agent.gen.manual_seed(7)

            def policy(o):
                s = torch.as_tensor(o, dtype=torch.float32).unsqueeze(0)
                return agent._plan_to_act(s).numpy()

            rets = np.asarray(episode_returns(policy, env, episodes, 0, agent.start_episode))
            print(f"| {label((method, rounds, frac), frac)} | {'yes' if warm else 'no'} | "
                  f"{rets.mean():.1f} ± {rets.std() / len(rets) ** 0.5:.1f} |", flush=True)


if __name__ == "__main__":
    main()
