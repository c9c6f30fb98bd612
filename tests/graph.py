"""Start the real node graph (separate processes) for a test, with small, fast settings."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "config" / "pendulum.yaml"

# A tiny but complete run: every stage, small nets, few updates.
FAST = {"actor_hidden": [32, 32], "critic_hidden": [32, 32], "model_hidden": [32],
        "batch_size": 32, "learning_starts": 64, "random_steps": 100, "plan_batch": 16,
        "pretrain_episodes": 1, "horizon": 2, "reduce_every": 1, "total_steps": 800,
        "eval_every": 2, "eval_episodes": 1, "checkpoint_every": 1, "weights_every": 5}


def ros_args(overrides: dict[str, Any], params: Path = PARAMS) -> list[str]:
    args = ["--ros-args", "--params-file", str(params)]
    for k, v in overrides.items():
        args += ["-p", f"{k}:={yaml.safe_dump(v, default_flow_style=True).strip().removesuffix('...').strip()}"]
    return args


def start(ros_env, out: Path, nodes=("learner", "policy", "sim"), params_file: Path = PARAMS,
          **over) -> dict:
    """The nodes on ``params_file`` (default: the pendulum's) with FAST and ``over`` on top."""
    params = {**FAST, "out_dir": str(out), **over}
    return {n: ros_env.spawn_node(f"gtmbmf_ros.nodes.{n}", ros_args(params, params_file))
            for n in nodes}
