"""curve.png: what the learning-curve figure shows, read from its Axes (not its pixels)."""
from __future__ import annotations

import csv
from pathlib import Path

import matplotlib.collections
import matplotlib.lines
import matplotlib.patches
import numpy as np
import pytest

from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.results import THRESHOLDS, learning_curve_figure, plot_learning_curve

ROOT = Path(__file__).resolve().parents[1]
# the run files' columns (README: "What make run does and prints")
EPISODE_FIELDS = ["episode", "env_steps", "return", "length", "stage", "horizon", "wall_s"]
EVAL_FIELDS = ["episode", "env_steps", "eval_return", "eval_std", "stage", "horizon"]


def _write(path: Path, fields: list[str], rows: list[dict]) -> Path:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return path


def _pendulum_run(tmp_path: Path, stages: list[int], lengths: list[int] | None = None):
    """episodes.csv / evals.csv as the trainer writes them: env_steps at each episode's end,
    the stage the episode ran in; one eval before training and one after each episode."""
    lengths = lengths or [200] * len(stages)
    eps, evs, steps = [], [{"episode": 0, "env_steps": 0, "eval_return": -1500.0,
                            "eval_std": 50.0, "stage": 1, "horizon": 10}], 0
    for i, (stage, n) in enumerate(zip(stages, lengths)):
        steps += n
        eps.append({"episode": i, "env_steps": steps, "return": -1000.0 + 100 * i,
                    "length": n, "stage": stage, "horizon": 10, "wall_s": i})
        evs.append({"episode": i + 1, "env_steps": steps, "eval_return": -1200.0 + 150 * i,
                    "eval_std": 20.0 + i, "stage": stage, "horizon": 10})
    return (_write(tmp_path / "episodes.csv", EPISODE_FIELDS, eps),
            _write(tmp_path / "evals.csv", EVAL_FIELDS, evs), evs)


def _spans(ax) -> list[tuple[float, float]]:
    out = []
    for p in ax.patches:
        if isinstance(p, matplotlib.patches.Rectangle):
            out.append((p.get_x(), p.get_x() + p.get_width()))
        else:  # older matplotlib draws axvspan as a Polygon
            xs = p.get_xy()[:, 0]
            out.append((xs.min(), xs.max()))
    return sorted(out)


def _hlines(ax) -> list[float]:
    return [ln.get_ydata()[0] for ln in ax.lines
            if isinstance(ln, matplotlib.lines.Line2D) and len(set(ln.get_ydata())) == 1
            and tuple(ln.get_xdata()) == (0, 1)]


@pytest.fixture
def figures():
    import matplotlib.pyplot as plt
    made = []
    yield made
    for fig in made:
        plt.close(fig)


def test_pendulum_curve_shading_threshold_spread_and_title(tmp_path, figures):
    # the pendulum's shape: 2 pre-training episodes (to 400), imitation to 1400, then DDPG
    episodes, evals, ev_rows = _pendulum_run(tmp_path, [1, 1, 2, 2, 2, 2, 2, 3, 3])
    cfg = load_config(ROOT / "config" / "pendulum.yaml")
    fig = learning_curve_figure(episodes, evals, config=cfg)
    figures.append(fig)
    ax, = fig.axes
    assert _spans(ax) == [(400, 1400)]      # from the end of the last pre-training episode
    assert _hlines(ax) == [-200.0]          # the pendulum's threshold
    assert ax.get_title() == "MujocoPendulum-v0, GT-Mb-Mf"
    # the eval spread: mean +- eval_std at every eval
    band, = [c for c in ax.collections if isinstance(c, matplotlib.collections.PolyCollection)]
    verts = np.concatenate([p.vertices for p in band.get_paths()])
    for r in ev_rows:
        at = verts[np.isclose(verts[:, 0], r["env_steps"])][:, 1]
        assert np.isclose(at.max(), r["eval_return"] + r["eval_std"])
        assert np.isclose(at.min(), r["eval_return"] - r["eval_std"])
    labels = ax.get_legend_handles_labels()[1]
    assert labels.count("imitation stage") == 1 and "threshold -200" in labels


def test_imitation_from_the_first_episode_and_several_stretches(tmp_path, figures):
    # no pre-training (E_p = 0), and stage 2 entered twice (a live `ros2 param set stage`)
    episodes, evals, _ = _pendulum_run(tmp_path, [2, 2, 3, 2, 3], [100, 50, 200, 30, 10])
    fig = learning_curve_figure(episodes, evals, task="Walker2d-v5", method="ddpg")
    figures.append(fig)
    ax, = fig.axes
    assert _spans(ax) == [(0, 150), (350, 380)]
    assert _hlines(ax) == [THRESHOLDS["Walker2d-v5"]]
    assert ax.get_title() == "Walker2d-v5, DDPG"


def test_explicit_threshold_and_a_task_without_one(tmp_path, figures):
    episodes, evals, _ = _pendulum_run(tmp_path, [1, 1, 1])
    fig = learning_curve_figure(episodes, evals, task="Ant-v5", method="mve")
    figures.append(fig)
    assert _hlines(fig.axes[0]) == [] and _spans(fig.axes[0]) == []
    fig = learning_curve_figure(episodes, evals, task="Ant-v5", threshold=2500)
    figures.append(fig)
    assert _hlines(fig.axes[0]) == [2500]
    assert fig.axes[0].get_title() == "Ant-v5"


def test_plot_writes_the_png(tmp_path):
    episodes, evals, _ = _pendulum_run(tmp_path, [1, 2, 3])
    png = tmp_path / "curve.png"
    plot_learning_curve(episodes, evals, png,
                        config=load_config(ROOT / "config" / "pendulum.yaml"))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
