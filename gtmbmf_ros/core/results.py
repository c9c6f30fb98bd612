"""Run outputs a person reads: CSV logs and the PNG learning curve."""
from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any


class CsvLog:
    """Append-only CSV with a fixed header.

    ``keep``: None starts an empty file; a number keeps that many complete data rows (a
    checkpoint records how many rows each log had when it was taken, so a resume drops the
    rows written after it, and a torn last line of a killed process is never kept)."""

    def __init__(self, path: Path, fields: list[str], keep: int | None = None):
        self.path, self.fields = Path(path), fields
        rows: list[dict] = []
        if keep is not None and self.path.exists():
            with self.path.open() as f:
                rows = [r for r in csv.DictReader(f) if _complete(r)][:keep]
        self.rows = len(rows)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # rewritten atomically: a process killed here leaves the old file or the new one
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, fields, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)

    def write(self, row: dict[str, Any]) -> None:
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, self.fields, extrasaction="ignore").writerow(row)
        self.rows += 1


def data_rows(path: Path) -> int:
    """Complete data rows in a CSV log (0 if there is none)."""
    if not Path(path).exists():
        return 0
    with Path(path).open() as f:
        return sum(1 for r in csv.DictReader(f) if _complete(r))


def _complete(row: dict) -> bool:
    """False for a torn line (a process killed mid-write): columns missing or extra, or an
    episode that is not a number."""
    if None in row or None in row.values():
        return False
    try:
        int(row["episode"])
    except (KeyError, TypeError, ValueError):
        return False
    return True


def read_csv(path: Path) -> list[dict[str, str]]:
    with Path(path).open() as f:
        return list(csv.DictReader(f))


# Eval return at which a task counts as learned: the thresholds docs/results.md measures
# steps-to-threshold against (bench/paper_bench.py TASKS). Tasks not listed get no line.
THRESHOLDS = {
    "gtmbmf/MujocoPendulum-v0": -200.0,
    "InvertedPendulum-v5": 950.0,
    "HalfCheetah-v5": 3500.0,
    "Hopper-v5": 1000.0,
    "Walker2d-v5": 1000.0,
    "LunarLanderContinuous-v3": 200.0,     # gymnasium's "solved"
}
METHOD_NAMES = {"gtmbmf": "GT-Mb-Mf", "ddpg": "DDPG", "mbmf": "Mb-Mf", "mpc": "pure MPC",
                "mve": "MVE"}
IMITATION_STAGE = "2"


def curve_title(task: str | None, method: str | None) -> str:
    """``"MujocoPendulum-v0, GT-Mb-Mf"``: the task without our registry namespace, the
    method by its paper name, each once."""
    parts = []
    if task:
        parts.append(task.split("/", 1)[1] if task.startswith("gtmbmf/") else task)
    if method:
        parts.append(METHOD_NAMES.get(method, method))
    return ", ".join(parts)


def imitation_spans(episodes: list[dict[str, str]]) -> list[tuple[int, int]]:
    """(first, last) env step of each stretch of imitation-stage episodes. A stretch starts
    where the episode before it ended (``env_steps`` is counted at episode end), or at 0."""
    spans, start, prev_end, last = [], None, 0, None
    for r in episodes:
        end = int(r["env_steps"])
        if r["stage"] == IMITATION_STAGE:
            if start is None:
                start = prev_end
            last = end
        elif start is not None:
            spans.append((start, last))
            start = None
        prev_end = end
    if start is not None:
        spans.append((start, last))
    return spans


def _number(value: str | None) -> float | None:
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def plot_learning_curve(episodes_csv: Path, evals_csv: Path, png: Path,
                        title: str | None = None, *, config: Any = None,
                        task: str | None = None, method: str | None = None,
                        threshold: float | None = None) -> None:
    """Write ``png``: training-episode returns and eval means (with their spread, +-
    eval_std) against env steps, the imitation stage shaded from where it starts, and the
    task's threshold line.

    The task (``trainer.env_id``), the method (``schedule.algo``) and the threshold
    (``THRESHOLDS[env_id]``) come from ``config`` unless given explicitly; ``title``
    replaces the title they make.
    """
    plt = _pyplot()
    fig = learning_curve_figure(episodes_csv, evals_csv, title, config=config, task=task,
                                method=method, threshold=threshold)
    try:
        fig.savefig(png, dpi=100)
    finally:
        plt.close(fig)


def learning_curve_figure(episodes_csv: Path, evals_csv: Path, title: str | None = None, *,
                          config: Any = None, task: str | None = None,
                          method: str | None = None, threshold: float | None = None):
    """The figure ``plot_learning_curve`` saves (one Axes); the caller closes it."""
    plt = _pyplot()
    if config is not None:
        task = task if task is not None else config.trainer.env_id
        method = method if method is not None else config.schedule.algo
    if threshold is None and task is not None:
        threshold = THRESHOLDS.get(task)
    eps, evs = read_csv(episodes_csv), read_csv(evals_csv)
    fig, ax = plt.subplots(figsize=(7, 4))
    try:
        _draw(ax, eps, evs, threshold)
        ax.set_title(title if title is not None else curve_title(task, method))
        fig.tight_layout()
    except BaseException:
        plt.close(fig)
        raise
    return fig


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")  # files only: no display needed, none opened
    import matplotlib.pyplot as plt
    return plt


def _draw(ax, eps: list[dict[str, str]], evs: list[dict[str, str]],
          threshold: float | None) -> None:
    if eps:
        ax.plot([int(r["env_steps"]) for r in eps], [float(r["return"]) for r in eps],
                ".", color="tab:gray", alpha=0.5, label="training episode")
        for i, (lo, hi) in enumerate(imitation_spans(eps)):
            ax.axvspan(lo, hi, color="tab:orange", alpha=0.1,
                       label="imitation stage" if i == 0 else None)
    sources = sorted({r.get("source") or "" for r in evs})
    colors = ["tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:cyan", "tab:olive"]
    for k, src in enumerate(sources):
        rows = [r for r in evs if (r.get("source") or "") == src]
        x = [int(r["env_steps"]) for r in rows]
        mean = [float(r["eval_return"]) for r in rows]
        name = "eval (deterministic mean)" + (f" {src}" if len(sources) > 1 else "")
        line, = ax.plot(x, mean, "-o", ms=3, color=colors[k % len(colors)], label=name)
        std = [_number(r.get("eval_std")) for r in rows]
        if rows and all(v is not None for v in std):
            ax.fill_between(x, [m - v for m, v in zip(mean, std)],
                            [m + v for m, v in zip(mean, std)], color=line.get_color(),
                            alpha=0.2, linewidth=0, label="eval +- 1 std" if k == 0 else None)
    if threshold is not None:
        ax.axhline(threshold, color="tab:red", linestyle="--", linewidth=1,
                   label=f"threshold {threshold:g}")
    ax.set_xlabel("env steps")
    ax.set_ylabel("return")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
