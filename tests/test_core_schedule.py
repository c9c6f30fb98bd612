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
