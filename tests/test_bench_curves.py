"""paper_bench's learning curves average seeds at equal env steps, not at equal eval index."""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from paper_bench import on_common_steps  # noqa: E402


def rows(pairs):
    return [{"env_steps": str(s), "eval_return": str(v)} for s, v in pairs]


def test_seeds_with_different_eval_steps_are_interpolated_onto_shared_steps():
    # seed 0 evaluates early and often (short episodes), seed 1 late; both rise 1 per step
    a = rows([(0, 0.0), (10, 10.0), (20, 20.0), (30, 30.0), (100, 100.0)])
    b = rows([(0, 0.0), (50, 50.0), (80, 80.0)])
    x, y = on_common_steps([a, b])
    assert x.tolist() == [0, 10, 20, 30, 50, 80]          # union, up to the shorter run's end
    assert np.allclose(y[0], x) and np.allclose(y[1], x)  # each seed's value at those steps
    # by eval index the 2nd evaluations (10 and 50 steps) would have been averaged as one


def test_equal_eval_steps_give_the_raw_values():
    a = rows([(0, -5.0), (200, -3.0), (400, -1.0)])
    b = rows([(0, -7.0), (200, -2.0), (400, -4.0)])
    x, y = on_common_steps([a, b])
    assert x.tolist() == [0, 200, 400]
    assert y.tolist() == [[-5.0, -3.0, -1.0], [-7.0, -2.0, -4.0]]
