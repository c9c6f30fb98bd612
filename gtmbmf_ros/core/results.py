"""Run outputs a person reads: CSV logs and the PNG learning curve."""
from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any


class CsvLog:
    """Append-only CSV with a fixed header; on resume, rows past the checkpoint are dropped."""

    def __init__(self, path: Path, fields: list[str], keep_until_episode: int | None = None):
        self.path, self.fields = Path(path), fields
        rows = []
        if keep_until_episode is not None and self.path.exists():
            with self.path.open() as f:
                rows = [r for r in csv.DictReader(f) if _episode(r) is not None
                        and _episode(r) <= keep_until_episode]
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


def _episode(row: dict) -> int | None:
    """The row's episode number, or None for a torn last line (a process killed mid-write)."""
    try:
        return int(row["episode"])
    except (KeyError, TypeError, ValueError):
        return None


def read_csv(path: Path) -> list[dict[str, str]]:
    with Path(path).open() as f:
        return list(csv.DictReader(f))


def plot_learning_curve(episodes_csv: Path, evals_csv: Path, png: Path, title: str) -> None:
    """Training-episode returns and eval means against env steps, imitation stage shaded."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    eps, evs = read_csv(episodes_csv), read_csv(evals_csv)
    fig, ax = plt.subplots(figsize=(7, 4))
    if eps:
        ax.plot([int(r["env_steps"]) for r in eps], [float(r["return"]) for r in eps],
                ".", alpha=0.4, label="training episode")
        imit = [int(r["env_steps"]) for r in eps if r["stage"] == "2"]
        if imit:
            ax.axvspan(min(imit), max(imit), color="tab:orange", alpha=0.1,
                       label="imitation stage")
    if evs:
        ax.plot([int(r["env_steps"]) for r in evs], [float(r["eval_return"]) for r in evs],
                "-o", ms=3, label="eval (deterministic mean)")
    ax.set_xlabel("env steps")
    ax.set_ylabel("return")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
