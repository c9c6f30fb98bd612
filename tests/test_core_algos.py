"""The five methods as records: the registry, and what each one makes the agent do per stage."""
import functools

import numpy as np
import pytest
import torch

from gtmbmf_ros.core import ddpg
from gtmbmf_ros.core.agent import Agent
from gtmbmf_ros.core.algos import ALGORITHMS, FINETUNE, IMITATION, PRETRAIN, Algorithm, algorithm
from gtmbmf_ros.core.config import ALGOS, Config, ScheduleConfig
from gtmbmf_ros.core.schedule import Schedule


def test_registry_holds_exactly_the_config_names():
    assert tuple(ALGORITHMS) == ALGOS
    assert all(algorithm(n).name == n for n in ALGOS)
    with pytest.raises(ValueError, match="unknown algo 'ppo'"):
        algorithm("ppo")
    with pytest.raises(ValueError, match="unknown algo"):      # a config built around validation
        Schedule(ScheduleConfig(algo="ppo"))


def test_a_malformed_record_is_refused():
    with pytest.raises(ValueError, match="stages"):
        Algorithm("x", "", stages=(4,))
    with pytest.raises(ValueError, match="critic_target"):
        Algorithm("x", "", stages=(1,), critic_target="q")
    with pytest.raises(ValueError, match="horizon_decay"):
        Algorithm("x", "", stages=(1,), horizon_decay="slow")


def small_cfg(algo: str, **planner) -> Config:
    cfg = Config()
    cfg.model.actor_hidden = cfg.model.critic_hidden = [16]
    cfg.model.model_hidden = [16]
    cfg.learn.batch_size, cfg.learn.learning_starts, cfg.learn.random_steps = 16, 16, 20
    cfg.planner.num_samples = 8
    for k, v in planner.items():
        setattr(cfg.planner, k, v)
    s = cfg.schedule
    s.algo, s.pretrain_episodes, s.horizon, s.reduce_every, s.imitation_episodes = \
        algo, 1, 3, 1, 2
    return cfg


@functools.cache
def trace(algo: str, steps: int = 150, episode_len: int = 25, terminal_value: bool = True):
    """Per update: (stage, H, what learned) and per act: (stage, whether it planned)."""
    cfg = small_cfg(algo, terminal_value=terminal_value)
    agent = Agent(3, 1, np.array([-1.0], np.float32), np.array([1.0], np.float32), cfg, 0)
    calls = {"plan": 0, "mve": 0}
    plan, mve = agent.plan, ddpg.mve_target

    def counting_plan(states):
        calls["plan"] += 1
        return plan(states)

    def counting_mve(*a, **k):
        calls["mve"] += 1
        return mve(*a, **k)

    agent.plan = counting_plan
    ddpg.mve_target, updates, acts = counting_mve, [], []
    threads = torch.get_num_threads()
    torch.set_num_threads(1)            # as the trainer runs; small MLPs crawl on a busy pool
    try:
        rng = np.random.default_rng(0)
        obs = rng.normal(size=3).astype(np.float32)
        for t in range(steps):
            stage, h, before = agent.schedule.stage, agent.schedule.horizon, dict(calls)
            a = agent.act(obs, explore=True)
            acts.append((stage, calls["plan"] > before["plan"]))
            nxt = (0.9 * obs + 0.1 * a.repeat(3)).astype(np.float32)
            agent.observe(obs, a, float(-np.sum(obs ** 2)), nxt, False, (t + 1) % episode_len == 0)
            before = dict(calls)
            losses = agent.update()
            if losses:
                updates.append((stage, h, frozenset(k for k in losses if k in (
                    "dynamics_loss", "critic_loss", "actor_loss", "imitation_loss")),
                    calls["mve"] > before["mve"]))
            obs = nxt
            if (t + 1) % episode_len == 0:
                agent.end_episode()
                obs = rng.normal(size=3).astype(np.float32)
    finally:
        ddpg.mve_target = mve
        torch.set_num_threads(threads)
    return agent, updates, acts


M, C, A, I = "dynamics_loss", "critic_loss", "actor_loss", "imitation_loss"

# What each method learns in each stage, from the paper's description of it (not from the code).
EXPECTED = {
    "gtmbmf": {PRETRAIN: {M, C, A}, IMITATION: {M, C, I}, FINETUNE: {C, A}},
    "mbmf": {PRETRAIN: {M, C, A}, IMITATION: {M, C, I}, FINETUNE: {C, A}},
    "ddpg": {PRETRAIN: {C, A}, FINETUNE: {C, A}},
    "mve": {PRETRAIN: {M, C, A}, FINETUNE: {M, C, A}},
    "mpc": {IMITATION: {M, C, A}},
}


@pytest.mark.parametrize("algo", ALGOS)
def test_each_method_learns_what_it_should_in_each_stage(algo):
    agent, updates, acts = trace(algo)
    seen = {}
    for stage, _, learned, _ in updates:
        seen.setdefault(stage, set()).update(learned)
        assert learned == EXPECTED[algo][stage], (algo, stage, learned)
    assert set(seen) == set(EXPECTED[algo]), f"{algo} walked stages {sorted(seen)}"
    used_mve = {u[3] for u in updates}
    assert used_mve == {algo == "mve"}
    planned_to_act = {stage for stage, planned in acts if planned}
    assert planned_to_act == ({IMITATION} if algo == "mpc" else set())
    assert agent.updates == len(updates)


def test_schedules_move_as_each_method_says():
    horizons = {}
    for algo in ALGOS:
        _, updates, _ = trace(algo)
        horizons[algo] = sorted({(stage, h) for stage, h, _, _ in updates})
    # 25-step episodes: stage 1 is episode 0, H = 3 drops by 1 per episode (E_rd = 1)
    assert horizons["gtmbmf"] == [(1, 3), (2, 1), (2, 2), (2, 3), (3, 0)]
    assert horizons["mbmf"] == [(1, 3), (2, 3), (3, 0)]        # E_mb = 2 episodes, then H = 0
    assert horizons["ddpg"] == horizons["mve"] == [(1, 3), (3, 0)]
    assert horizons["mpc"] == [(2, 3)]


def test_mpc_without_terminal_value_trains_only_the_model():
    agent, updates, acts = trace("mpc", steps=60, terminal_value=False)
    assert updates and all(learned == {M} for _, _, learned, _ in updates)
    assert agent.updates == 0                 # no actor-critic update was made
    assert all(planned for _, planned in acts)   # no random phase: it plans from step 0
