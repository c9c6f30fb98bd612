"""The three-stage schedule and its external controls."""
import pytest

from gtmbmf_ros.core.config import ScheduleConfig
from gtmbmf_ros.core.schedule import FINETUNE, IMITATION, PRETRAIN, Schedule


def walk(sch, n):
    seen = []
    for _ in range(n):
        sch.end_episode()
        seen.append((sch.stage, sch.horizon))
    return seen


def test_gtmbmf_walks_pretrain_imitation_reductions_finetune():
    sch = Schedule(ScheduleConfig(algo="gtmbmf", pretrain_episodes=3, horizon=3, reduce_every=2))
    assert (sch.stage, sch.horizon) == (PRETRAIN, 3)
    assert walk(sch, 10) == [(1, 3), (1, 3), (2, 3), (2, 3), (2, 2), (2, 2), (2, 1), (2, 1),
                             (3, 0), (3, 0)]
    assert sch.episode == 10 and not sch.imitating


def test_min_horizon_ends_imitation_instead_of_planning_below_it():
    sch = Schedule(ScheduleConfig(algo="gtmbmf", pretrain_episodes=1, horizon=5, reduce_every=1,
                                  min_horizon=3))
    assert walk(sch, 6) == [(2, 5), (2, 4), (2, 3), (3, 0), (3, 0), (3, 0)]
    # read at each reduction, so a live change applies to the next one
    live = Schedule(ScheduleConfig(algo="gtmbmf", pretrain_episodes=1, horizon=5,
                                   reduce_every=1))
    assert walk(live, 2) == [(2, 5), (2, 4)]
    live.cfg.min_horizon = 4
    assert walk(live, 1) == [(3, 0)]


def test_ddpg_never_imitates_and_mbmf_switches_hard():
    ddpg = Schedule(ScheduleConfig(algo="ddpg", pretrain_episodes=2, horizon=5))
    assert [s for s, _ in walk(ddpg, 4)] == [1, 3, 3, 3]
    mbmf = Schedule(ScheduleConfig(algo="mbmf", pretrain_episodes=1, horizon=4,
                                   imitation_episodes=3))
    assert walk(mbmf, 6) == [(2, 4), (2, 4), (2, 4), (3, 0), (3, 0), (3, 0)]


def test_mpc_plans_forever():
    sch = Schedule(ScheduleConfig(algo="mpc", horizon=4))
    assert set(walk(sch, 20)) == {(IMITATION, 4)}


def test_external_horizon_and_stage_changes_are_honoured():
    sch = Schedule(ScheduleConfig(pretrain_episodes=1, horizon=5, reduce_every=2))
    walk(sch, 2)
    assert (sch.stage, sch.horizon) == (IMITATION, 5)
    sch.set(horizon=3)
    assert sch.horizon == 3 and sch.imitating
    assert walk(sch, 2) == [(2, 3), (2, 2)]          # the reduction clock restarted
    sch.set(horizon=0)                               # H = 0 in stage 2 ends imitation
    assert (sch.stage, sch.horizon) == (FINETUNE, 0)
    sch.set(stage=2, horizon=4)
    assert (sch.stage, sch.horizon) == (IMITATION, 4)


@pytest.mark.parametrize("change,reason", [
    ({"stage": 3, "horizon": 2}, "stage 3"),
    ({"stage": 4}, "stage must be"),
    ({"horizon": 99}, "horizon must be"),
    ({"stage": 2, "horizon": 0}, "needs horizon"),
])
def test_inconsistent_changes_are_refused_and_change_nothing(change, reason):
    sch = Schedule(ScheduleConfig(pretrain_episodes=1, horizon=5))
    walk(sch, 1)
    before = sch.state_dict()
    with pytest.raises(ValueError, match=reason):
        sch.set(**change)
    assert sch.state_dict() == before


def test_state_round_trip():
    sch = Schedule(ScheduleConfig(pretrain_episodes=1, horizon=5, reduce_every=1))
    walk(sch, 3)
    other = Schedule(ScheduleConfig(pretrain_episodes=1, horizon=5, reduce_every=1))
    other.load_state_dict(sch.state_dict())
    assert other.state == sch.state


def walk_steps(sch, lengths):
    """End episodes of the given lengths; return (stage, horizon) after each."""
    total, seen = sch.state.env_steps, []
    for n in lengths:
        total += n
        sch.end_episode(total)
        seen.append((sch.stage, sch.horizon))
    return seen


def test_step_counted_schedule_ignores_how_short_episodes_are():
    sch = Schedule(ScheduleConfig(pretrain_episodes=1, pretrain_steps=100, horizon=2,
                                  reduce_every=1, reduce_every_steps=50))
    # ten 9-step episodes (an early-terminating task): an episode count would be in stage 3
    assert walk_steps(sch, [9] * 10) == [(PRETRAIN, 2)] * 10
    assert walk_steps(sch, [9, 10, 30, 30, 1, 60]) == [
        (PRETRAIN, 2),      # 99 < 100
        (IMITATION, 2),     # 109: imitation starts, its clock at 109
        (IMITATION, 2),     # 139: 30 steps at H 2
        (IMITATION, 1),     # 169: 60 >= 50 -> H 1, the clock restarts at 169
        (IMITATION, 1),     # 170
        (FINETUNE, 0)]      # 230: 61 >= 50


def test_step_counted_mbmf_and_live_change_restart_the_clock():
    mbmf = Schedule(ScheduleConfig(algo="mbmf", pretrain_steps=10, horizon=3,
                                   imitation_steps=100))
    assert walk_steps(mbmf, [10, 50, 49, 1]) == [(2, 3), (2, 3), (2, 3), (3, 0)]
    sch = Schedule(ScheduleConfig(pretrain_steps=10, horizon=5, reduce_every_steps=100))
    walk_steps(sch, [10, 90])                  # 100 steps, 90 of them at H 5
    sch.set(horizon=4)                         # a live change restarts the step clock
    assert walk_steps(sch, [20, 79, 1]) == [(2, 4), (2, 4), (2, 3)]


def test_step_counted_state_survives_a_checkpoint():
    cfg = ScheduleConfig(pretrain_steps=10, horizon=3, reduce_every_steps=100)
    a = Schedule(cfg)
    walk_steps(a, [10, 60])
    b = Schedule(cfg)
    b.load_state_dict(a.state_dict())
    b.end_episode(170)                          # 100 steps after imitation began at 10
    assert (b.stage, b.horizon) == (IMITATION, 2)


def test_agent_feeds_its_env_step_count_to_the_schedule():
    import numpy as np

    from gtmbmf_ros.core.agent import Agent
    from gtmbmf_ros.core.config import load_config
    cfg = load_config(None, {"pretrain_steps": 5, "horizon": 2, "learning_starts": 10**6})
    agent = Agent(3, 1, np.array([-1.0]), np.array([1.0]), cfg)
    obs = np.zeros(3, np.float32)
    for episode_len in (3, 3):
        for _ in range(episode_len):
            agent.observe(obs, np.zeros(1, np.float32), 0.0, obs, False, False)
        agent.end_episode()
    assert agent.schedule.stage == IMITATION and agent.schedule.state.env_steps == 6
