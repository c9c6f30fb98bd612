"""bench/crossings.py: the sustained crossing and the seed-by-seed comparison with a reference
group (issue 17 item 6's "never later than DDPG on a seed")."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from crossings import later_seeds, sustained  # noqa: E402


def rows(pairs):
    return [{"env_steps": str(s), "eval_return": str(v)} for s, v in pairs]


def test_sustained_is_the_step_after_which_every_eval_holds():
    ev = rows([(200, -900), (400, -150), (600, -300), (800, -180), (1000, -170)])
    assert sustained(ev, -200) == 800              # the crossing at 400 did not hold
    assert sustained(rows([(200, -150), (400, -201)]), -200) is None   # fell at the end
    assert sustained(rows([(200, -200)]), -200) == 200                 # at the threshold holds


def test_later_seeds_compares_seed_by_seed_and_counts_unsustained_as_latest():
    ref = [("ddpg_s0", 1200), ("ddpg_s1", None), ("ddpg_s2", 1000), ("ddpg_s5", 600)]
    runs = [("gt_s0", 600), ("gt_s1", None), ("gt_s2", None), ("gt_s3", 400), ("gt_s5", 800)]
    later, shared = later_seeds(runs, ref)
    # s0 sooner; s1 both unsustained (a tie, not later); s2 unsustained against 1,000;
    # s3 has no reference run; s5 800 against 600
    assert (later, shared) == ([2, 5], 4)
    assert later_seeds(ref, ref) == ([], 4)
