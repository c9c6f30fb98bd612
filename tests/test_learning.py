"""Learning test (small budget): GT-Mb-Mf on the MuJoCo pendulum clearly improves."""
import pytest

from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.core.trainer import Trainer


@pytest.mark.learning
def test_gtmbmf_improves_on_mujoco_pendulum(tmp_path):
    cfg = load_config("config/pendulum.yaml", {"total_steps": 3000, "eval_every": 3,
                                                "eval_episodes": 5, "checkpoint_every": 0,
                                                "seed": 1})
    Trainer(cfg, tmp_path, quiet=True).train()
    evals = [float(r["eval_return"]) for r in read_csv(tmp_path / "evals.csv")]
    stages = {r["stage"] for r in read_csv(tmp_path / "episodes.csv")}
    assert {"1", "2", "3"} <= stages, f"schedule did not walk all stages: {stages}"
    initial, best = evals[0], max(evals[1:])
    assert best > initial + 400, f"no clear improvement: initial {initial:.0f}, best {best:.0f}"
    assert (tmp_path / "curve.png").stat().st_size > 1000
