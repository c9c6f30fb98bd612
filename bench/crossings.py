"""First and sustained threshold crossings of finished runs (evals.csv), per run and median.

    .venv/bin/python bench/crossings.py [--threshold -200] [--png F] [--qualify] [--reference NAME] RUN_DIR ...

first: env steps of the first eval >= threshold. sustained: env steps after which every later
eval of the run stays >= threshold (None if the last eval is below: not sustained within the
run's budget). Runs are grouped by their directory name without the ``_s<seed>`` suffix;
unfinished runs (no ``done.json``, the bench scripts' marker) are left out unless ``--partial``.
``--png``: per group, the share of its runs at or above the threshold at each eval (what the
sustained figure summarises) and the median eval return, against env steps.
``--reference NAME``: for every other group, the seeds it shares with group NAME on which it
settles later than NAME does (issue 17 item 6's "never later than DDPG on a seed"); a run that
is not sustained counts as settling after every run that is, and two unsustained runs tie.
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import steps_to  # noqa: E402
from paper_bench import quantile  # noqa: E402

from gtmbmf_ros.core.results import read_csv  # noqa: E402


def sustained(evals: list[dict], threshold: float) -> int | None:
    """Env steps of the first eval from which on every eval is >= threshold."""
    at = None
    for r in evals:
        if float(r["eval_return"]) >= threshold:
            at = int(r["env_steps"]) if at is None else at
        else:
            at = None
    return at


def seed_of(run: str) -> int:
    """The seed in a run folder's name (``<variant>_s<seed>``)."""
    return int(re.search(r"_s(\d+)$", run).group(1))


def later_seeds(runs: list[tuple[str, int | None]], reference: list[tuple[str, int | None]]
                ) -> tuple[list[int], int]:
    """(seeds on which ``runs`` settle later than ``reference``, seeds the two share), from
    (run name, sustained env steps or None) pairs."""
    inf = float("inf")
    ref = {seed_of(r): inf if v is None else v for r, v in reference}
    own = {seed_of(r): inf if v is None else v for r, v in runs}
    shared = sorted(set(ref) & set(own))
    return [s for s in shared if own[s] > ref[s]], len(shared)


def plot(groups: dict[str, list[list[dict]]], threshold: float, png: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (share, ret) = plt.subplots(1, 2, figsize=(11, 4))
    for name, curves in groups.items():
        n = min(len(c) for c in curves)          # equal-length episodes: the same eval steps
        x = [int(r["env_steps"]) for r in curves[0][:n]]
        y = np.array([[float(r["eval_return"]) for r in c[:n]] for c in curves])
        share.plot(x, (y >= threshold).mean(0) * 100, marker=".", label=f"{name} ({len(curves)})")
        ret.plot(x, np.median(y, 0), marker=".", label=name)
    share.set_ylabel(f"runs with eval >= {threshold:g} (%)")
    ret.set_ylabel("median eval return")
    ret.axhline(threshold, color="grey", lw=0.8, ls="--")
    for ax in (share, ret):
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    share.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threshold", type=float, default=-200.0)
    ap.add_argument("--partial", action="store_true", help="include unfinished runs")
    ap.add_argument("--png", type=Path, help="write the share-above-threshold figure here")
    ap.add_argument("--qualify", action="store_true", help="name groups parent/name: runs of "
                    "the same name from different benches (SB3's sac_s0, our sac_s0) apart")
    ap.add_argument("--reference", help="the group (name as printed) to compare every other "
                    "group's sustained crossing with, seed by seed")
    ap.add_argument("runs", nargs="+")
    args = ap.parse_args()
    groups: dict[str, list[tuple[str, int | None, int | None, int]]] = {}
    curves: dict[str, list[list[dict]]] = {}
    for d in map(Path, args.runs):
        evals = read_csv(d / "evals.csv") if (d / "evals.csv").exists() else []
        if not evals or not (args.partial or (d / "done.json").exists()):
            continue
        name = re.sub(r"_s\d+$", "", d.name)
        name = f"{d.resolve().parent.name}/{name}" if args.qualify else name
        curves.setdefault(name, []).append(evals)
        groups.setdefault(name, []).append((d.name, steps_to(evals, args.threshold),
                                            sustained(evals, args.threshold),
                                            int(evals[-1]["env_steps"])))
    for name, rows in groups.items():
        for run, first, sus, last in rows:
            print(f"{run}: first {first}, sustained {sus} (evals up to {last} steps)")
        inf = float("inf")
        med = [quantile([inf if v is None else v for v in col], 0.5)
               for col in ([r[1] for r in rows], [r[2] for r in rows])]
        print(f"{name}: {len(rows)} runs, median first {med[0]:.0f}, median sustained "
              f"{med[1]:.0f} (inf: not reached / not sustained by the run's last eval)")
    if args.reference:
        if args.reference not in groups:
            sys.exit(f"--reference {args.reference}: no such group (have: {', '.join(groups)})")
        ref = [(r[0], r[2]) for r in groups[args.reference]]
        for name, rows in groups.items():
            if name != args.reference:
                later, shared = later_seeds([(r[0], r[2]) for r in rows], ref)
                print(f"{name}: sustained later than {args.reference} on {len(later)} of "
                      f"{shared} shared seeds {later}")
    if args.png:
        plot(curves, args.threshold, args.png)
        print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
