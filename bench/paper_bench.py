"""Issue-5 bench: GT-Mb-Mf against DDPG, Mb-Mf, pure MPC and MVE on the paper's tasks.

    .venv/bin/python bench/paper_bench.py --task pendulum --seeds 3 [--budget 10000]
        [--methods gtmbmf,ddpg,mbmf,mpc,mve] [--out runs/paper]
    .venv/bin/python bench/paper_bench.py --task pendulum --ablation E_p   # K, terminal, E_rd
    .venv/bin/python bench/paper_bench.py --task pendulum --variants "K256:num_samples=256;Erd2:reduce_every=2"

A fixed budget per run, resumable (finished runs are reused, interrupted ones resume from
their checkpoint). Writes per run the trainer's CSVs, and per task ``summary.md`` (median
and IQR over seeds of steps-to-threshold and of the eval return at fixed budgets) and
``curves.png`` (mean eval return with a min-max band, the imitation stage marked).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import parse_variants, run_training, steps_to  # noqa: E402

from gtmbmf_ros.core.results import read_csv  # noqa: E402

TASKS = {   # config, threshold for steps-to-threshold, budgets at which returns are read
    "pendulum": ("config/pendulum.yaml", -200.0, (3000, 10_000, 20_000)),
    "inverted_pendulum": ("config/inverted_pendulum.yaml", 950.0, (5000, 10_000, 20_000)),
    "half_cheetah": ("config/half_cheetah.yaml", 3500.0, (10_000, 25_000, 50_000)),
    "hopper": ("config/hopper.yaml", 1000.0, (10_000, 20_000, 30_000, 100_000)),
    "walker2d": ("config/walker2d.yaml", 1000.0, (10_000, 20_000, 30_000, 100_000)),
    # 200: gymnasium's "solved" for LunarLander
    "lunar_lander": ("config/lunar_lander.yaml", 200.0, (50_000, 100_000, 200_000)),
}
METHODS = {
    "gtmbmf": {"algo": "gtmbmf"},
    "ddpg": {"algo": "ddpg"},
    "mbmf": {"algo": "mbmf"},                     # imitation length matched below
    "mpc": {"algo": "mpc", "terminal_value": False, "horizon": 15, "num_samples": 200},
    "mve": {"algo": "mve", "mve_horizon": 2},
}
ABLATIONS = {
    "E_p": [{"pretrain_episodes": v} for v in (1, 3, 10)],
    "K": [{"num_samples": v} for v in (5, 20, 100)],
    "terminal": [{"terminal_value": v} for v in (True, False)],
    "E_rd": [{"reduce_every": v} for v in (1, 2, 5)],
}


def matched_mbmf(config: str) -> dict:
    """Mb-Mf imitates as long as GT-Mb-Mf does (H * E_rd, episodes or steps), as in the paper."""
    from gtmbmf_ros.core.config import load_config
    sc = load_config(config).schedule
    if sc.reduce_every_steps:                    # a step-counted schedule: match it in steps
        return {"imitation_steps": sc.horizon * sc.reduce_every_steps}
    return {"imitation_episodes": sc.horizon * sc.reduce_every}


def eval_at(evals: list[dict], budget: int) -> float:
    """Last eval return at or before ``budget`` env steps."""
    vals = [float(r["eval_return"]) for r in evals if int(r["env_steps"]) <= budget]
    return vals[-1] if vals else float("nan")


def quantile(xs: list[float], p: float) -> float:
    """Linear-interpolated quantile where a run that never reached the threshold is +inf:
    any interpolation touching inf is inf (numpy would give nan)."""
    a = sorted(xs)
    pos = p * (len(a) - 1)
    lo, hi = int(np.floor(pos)), int(np.ceil(pos))
    if np.isinf(a[lo]) or np.isinf(a[hi]):
        return float("inf")
    return a[lo] + (a[hi] - a[lo]) * (pos - lo)


def q(xs: list[float]) -> str:
    a = [float(x) if x is not None else float("inf") for x in xs]
    if not a:
        return "-"
    return f"{quantile(a, 0.5):.0f} [{quantile(a, 0.25):.0f}, {quantile(a, 0.75):.0f}]"


def on_common_steps(curves: list[list[dict]]) -> tuple[np.ndarray, np.ndarray]:
    """Every seed's eval returns at the same env steps: the union of their eval steps up to
    the shortest run's last, each curve linearly interpolated there. Why: on early-terminating
    tasks the k-th evaluation of two seeds falls at different env steps (equal-length
    episodes give identical steps, where this changes nothing)."""
    steps = [np.array([int(r["env_steps"]) for r in c]) for c in curves]
    vals = [np.array([float(r["eval_return"]) for r in c]) for c in curves]
    end = min(s[-1] for s in steps)
    x = np.unique(np.concatenate([s[s <= end] for s in steps]))
    return x, np.array([np.interp(x, s, v) for s, v in zip(steps, vals)])


def plot(task: str, runs: dict[str, list[Path]], png: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, dirs in runs.items():
        curves = [read_csv(d / "evals.csv") for d in dirs]
        if min(len(c) for c in curves) == 0:
            continue
        x, y = on_common_steps(curves)
        line, = ax.plot(x, y.mean(0), label=name)
        ax.fill_between(x, y.min(0), y.max(0), color=line.get_color(), alpha=0.15)
        imit = [int(r["env_steps"]) for r in read_csv(dirs[0] / "episodes.csv")
                if r["stage"] == "2"]
        if imit and name != "mpc":
            ax.plot([min(imit), max(imit)], [ax.get_ylim()[0]] * 2, lw=4,
                    color=line.get_color(), alpha=0.6, solid_capstyle="butt")
    ax.set_xlabel("env steps")
    ax.set_ylabel("eval return (mean over seeds, band: min-max)")
    ax.set_title(f"{task}: bars on the x axis mark each method's imitation stage")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", choices=TASKS, default="pendulum")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--ablation", choices=ABLATIONS)
    ap.add_argument("--variants", help="ad-hoc GT-Mb-Mf variants for a sweep: "
                    "'name:key=value,key=value;name2:...' (values parsed as YAML)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seed-from", type=int, default=0, help="the first seed (seeds "
                    "seed_from .. seed_from + seeds - 1: split seeds over processes)")
    ap.add_argument("--budget", type=int)
    ap.add_argument("--eval-every", type=int, default=1)
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--out", default="runs/paper")
    args = ap.parse_args()
    config, threshold, budgets = TASKS[args.task]
    budget = args.budget or budgets[-1]
    budgets = tuple(b for b in budgets if b <= budget) or (budget,)
    if args.variants:
        import yaml
        variants = {name: {"algo": "gtmbmf", **{k: yaml.safe_load(v) for k, v in sets.items()}}
                    for name, sets in parse_variants(args.variants).items()}
    elif args.ablation:
        variants = {f"gtmbmf {k}={v}": {"algo": "gtmbmf", k: v}
                    for over in ABLATIONS[args.ablation] for k, v in over.items()}
    else:
        variants = {m: dict(METHODS[m]) for m in args.methods.split(",")}
        if "mbmf" in variants:
            variants["mbmf"].update(matched_mbmf(config))
    root = Path(args.out) / args.task
    runs: dict[str, list[Path]] = {}
    rows = []
    for name, over in variants.items():
        found, at = [], {b: [] for b in budgets}
        for seed in range(args.seed_from, args.seed_from + args.seeds):
            out = root / (name.replace(" ", "_").replace("=", "") + f"_s{seed}")
            evals = run_training(config, {**over, "seed": seed, "total_steps": budget,
                                          "eval_every": args.eval_every,
                                          "eval_episodes": args.eval_episodes,
                                          "checkpoint_every": 5}, out)
            runs.setdefault(name, []).append(out)
            found.append(steps_to(evals, threshold))
            for b in budgets:
                at[b].append(eval_at(evals, b))
            print(f"{args.task} {name} seed {seed}: steps to {threshold:g}: {found[-1]}, "
                  + ", ".join(f"@{b}: {at[b][-1]:.0f}" for b in budgets), flush=True)
        per_seed = ", ".join("-" if f is None else str(f) for f in found)
        rows.append(f"| {name} | {q(found)} | {per_seed} | "
                    + " | ".join(q(at[b]) for b in budgets) + " |")
    header = (f"| method | steps to eval >= {threshold:g} (median [IQR]; inf = not reached) | "
              "per seed (- = not reached) | "
              + " | ".join(f"eval return @ {b}" for b in budgets) + " |")
    table = "\n".join([header, "|" + "---|" * (3 + len(budgets)), *rows])
    tag = args.ablation or ("variants" if args.variants else "methods")
    if args.seed_from:                      # a split over processes: one summary per part
        tag += f"_s{args.seed_from}-{args.seed_from + args.seeds - 1}"
    (root / f"summary_{tag}.md").write_text(
        f"{args.task}, {args.seeds} seeds, budget {budget}, eval every {args.eval_every} "
        f"episodes x {args.eval_episodes} deterministic episodes\n\n{table}\n")
    plot(args.task, runs, root / f"curves_{tag}.png")
    print(table)
    print(f"wrote {root}/summary_{tag}.md and curves_{tag}.png")


if __name__ == "__main__":
    main()
