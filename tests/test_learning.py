"""Learning test (small budget): GT-Mb-Mf on the MuJoCo pendulum clearly improves."""
import pytest

from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.core.trainer import Trainer


@pytest.mark.learning
@pytest.mark.timeout(3000)  # 1,500 s on 2 cores shared with ~7 other jobs (pytest.ini)
def test_gtmbmf_improves_on_mujoco_pendulum(tmp_path):
    # This test asks for a clear improvement through every stage, not for the shipped
    # config's sample efficiency (docs/results.md), so it runs the cheap imitation labels:
    # K 64, one planner call per env step shared by its 4 updates (fast labels, the last 4
    # calls' labels together); the imitation stage costs about a tenth of the shipped one's.
    # H 5: stages 1, 2 and 3 within 1,800 steps (stage 3 from 1,400)
    cfg = load_config("config/pendulum.yaml", {"total_steps": 1800, "eval_every": 3,
                                                "eval_episodes": 5, "checkpoint_every": 0,
                                                "seed": 1, "num_samples": 64, "horizon": 5,
                                                "plan_every": 4, "plan_precision": "fast",
                                                "label_memory": 4})
    Trainer(cfg, tmp_path, quiet=True).train()
    evals = [float(r["eval_return"]) for r in read_csv(tmp_path / "evals.csv")]
    stages = {r["stage"] for r in read_csv(tmp_path / "episodes.csv")}
    assert {"1", "2", "3"} <= stages, f"schedule did not walk all stages: {stages}"
    initial, best = evals[0], max(evals[1:])
    assert best > initial + 400, f"no clear improvement: initial {initial:.0f}, best {best:.0f}"
    assert (tmp_path / "curve.png").stat().st_size > 1000


def test_resume_after_a_crash_past_the_checkpoint_keeps_each_episode_once(tmp_path):
    """A run killed after logging an episode but before its next checkpoint re-runs that
    episode on resume; episodes.csv and evals.csv must not hold it twice."""
    over = {"total_steps": 400, "eval_every": 1, "eval_episodes": 1, "checkpoint_every": 2,
            "random_steps": 100, "learning_starts": 64, "pretrain_episodes": 1, "horizon": 2,
            "num_samples": 8, "updates_per_step": 1, "seed": 3}
    Trainer(load_config("config/pendulum.yaml", over), tmp_path, quiet=True).train()
    # the crash: episode 2 (0-based) and its eval were logged, the checkpoint after 4 was not
    with (tmp_path / "episodes.csv").open("a") as f:
        f.write("2,600,-1000.0,200,2,2,1.0,\n")
    with (tmp_path / "evals.csv").open("a") as f:
        f.write("3,600,-1000.0,0.0,2,2,\n")
    Trainer(load_config("config/pendulum.yaml", {**over, "total_steps": 800, "resume": True}),
            tmp_path, quiet=True).train()
    episodes = [int(r["episode"]) for r in read_csv(tmp_path / "episodes.csv")]
    evals = [int(r["episode"]) for r in read_csv(tmp_path / "evals.csv")]
    assert episodes == [0, 1, 2, 3], episodes
    assert evals == [0, 1, 2, 3, 4], evals
    assert -1000.0 not in [float(r["return"]) for r in read_csv(tmp_path / "episodes.csv")]
