"""bench/final_eval.py scores the policy a run trained, from its checkpoint, without touching it."""
import hashlib
import sys
from pathlib import Path

import pytest

from gtmbmf_ros.core.config import load_config
from gtmbmf_ros.core.episodes import EVAL_SEED_OFFSET
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.core.trainer import Trainer

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from final_eval import run_returns  # noqa: E402


def test_final_eval_reproduces_the_runs_last_evaluation(tmp_path):
    seed = 5
    over = {"total_steps": 400, "eval_every": 2, "eval_episodes": 2, "checkpoint_every": 2,
            "random_steps": 100, "learning_starts": 64, "pretrain_episodes": 1, "horizon": 2,
            "num_samples": 8, "updates_per_step": 1, "seed": seed}
    Trainer(load_config("config/pendulum.yaml", over), tmp_path, quiet=True).train()
    ckpt = tmp_path / "checkpoint.pt"
    digest = hashlib.sha256(ckpt.read_bytes()).hexdigest()
    last = read_csv(tmp_path / "evals.csv")[-1]
    # the trainer's own eval resets (seed + offset + i): same policy, same starts, same returns
    algo, steps, rets = run_returns(tmp_path, 2, seed + EVAL_SEED_OFFSET)
    assert algo == "gtmbmf"
    assert steps == int(last["env_steps"]) == 400
    assert rets.mean() == pytest.approx(float(last["eval_return"]), abs=1e-6)
    assert hashlib.sha256(ckpt.read_bytes()).hexdigest() == digest
