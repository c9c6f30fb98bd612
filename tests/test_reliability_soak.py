"""The CI variant of bench/soak.py: at least 32 s of real-time running (50 Hz) with random
live parameter changes, and on until 10 changes were made and each node's memory sampled 5
times (a loaded machine is slower at both; 300 s at most). No crash, no message lost on the
reliable topics, every valid change accepted and in force, bounded memory growth (generous:
< 50 MB per node after warm-up)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[1]


def load_soak():
    spec = importlib.util.spec_from_file_location("soak", REPO / "bench" / "soak.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_soak_realtime_with_live_changes(tmp_path):
    soak = load_soak()
    r = soak.soak(duration=32, rate=50, seed=1, change_every=2.0, warmup=10,
                  out=tmp_path, log=lambda *_: None, min_changes=10, min_rss_samples=5,
                  max_duration=300)
    print("\n" + soak.table(r))
    assert r["exit_codes"] == {"sim": 0, "policy": 0, "learner": 0}
    for k in ("observation_gaps", "transition_gaps", "command_gaps", "observation_dups",
              "transition_dups", "learner_lost", "learner_backlog_drops", "learner_drops"):
        assert r[k] == 0, (k, r[k])
    assert r["transitions"] > 0 and r["commands"] > 0 and r["checkpoint_env_steps"] > 0
    assert r["param_changes"] >= 10 and r["param_refused"] == []
    assert r["param_accepted"] == r["param_changes"]
    assert r["params_in_force"] and all(r["params_in_force"].values())
    for node, m in r["rss"].items():
        assert m["samples"] >= 5, node
        assert m["growth_mb"] < 50, (node, m)
