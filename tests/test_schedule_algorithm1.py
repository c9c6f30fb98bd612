"""The episode-counted GT-Mb-Mf schedule against Algorithm 1 written as a formula.

The ROS tests state their expected (stage, H) sequences literally; this is the one property
test: for every small (E_p, H, E_rd), the Schedule the learner and the trainer run walks the
sequence that the paper's rules give in closed form.
"""
from __future__ import annotations

import itertools

import pytest

from gtmbmf_ros.core.config import ScheduleConfig
from gtmbmf_ros.core.schedule import Schedule


def algorithm1(pretrain: int, h0: int, reduce_every: int, episodes: int) -> list:
    """(stage, H) after each of ``episodes`` training episodes: stage 1 until E_p episodes
    are done, then stage 2 at H0, H one lower after every E_rd further episodes, and at
    H = 0 stage 3 (with H0 = 0 straight to stage 3)."""
    out = []
    for done in range(1, episodes + 1):
        if done < pretrain:
            out.append((1, h0))
            continue
        h = max(h0 - (done - pretrain) // reduce_every, 0)
        out.append((2, h) if h > 0 else (3, 0))
    return out


@pytest.mark.parametrize("pretrain,h0,reduce_every",
                         list(itertools.product(range(5), range(5), range(1, 4))))
def test_schedule_walks_algorithm_1(pretrain, h0, reduce_every):
    sch = Schedule(ScheduleConfig(algo="gtmbmf", pretrain_episodes=pretrain, horizon=h0,
                                  reduce_every=reduce_every))
    walked = []
    for _ in range(pretrain + h0 * reduce_every + 3):
        sch.end_episode()
        walked.append((sch.stage, sch.horizon))
    assert walked == algorithm1(pretrain, h0, reduce_every, len(walked))


def test_the_formula_itself():
    # the configuration of tests/graph.py FAST (the ROS tests' literal sequence)
    assert algorithm1(1, 2, 1, 4) == [(2, 2), (2, 1), (3, 0), (3, 0)]
    assert algorithm1(3, 2, 2, 8) == [(1, 2), (1, 2), (2, 2), (2, 2), (2, 1), (2, 1), (3, 0),
                                      (3, 0)]
