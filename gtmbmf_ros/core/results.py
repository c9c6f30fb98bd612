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
