"""The benches record the machine each training segment ran on (float32 trajectories differ
across CPUs with the same code and seed)."""
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from common import machine, note_machine  # noqa: E402


def test_machine_names_the_cpu_and_the_numeric_packages():
    m = machine()
    assert m["cpu"]
    assert m["torch"].startswith("2.13.0")          # the pinned build this suite runs on
    assert m["numpy"] and m["mujoco"] and m["gymnasium"]
    assert isinstance(m["avx512f"], bool) and isinstance(m["amx_bf16"], bool)


def test_each_segment_of_a_resumed_run_is_appended(tmp_path):
    out = tmp_path / "run"
    note_machine(out)
    note_machine(out)
    seen = json.loads((out / "machine.json").read_text())
    assert len(seen) == 2 and seen[0]["cpu"] == seen[1]["cpu"]
    assert not list(out.glob("*.tmp"))


def test_variants_syntax_is_one_for_every_bench():
    """`--variants` as paper_bench, imitation_speed and wallclock read it: a list value keeps
    its commas, spaces around names and keys go, and a malformed item is one line."""
    import pytest

    from common import parse_variants

    got = parse_variants("h128:learner=sac,actor_hidden=[128,128],plan_every=4; m8 : k=v;")
    assert got == {"h128": {"learner": "sac", "actor_hidden": "[128,128]", "plan_every": "4"},
                   "m8": {"k": "v"}}
    assert parse_variants(None) == {} and parse_variants("") == {}
    for bad in ("novalue", "name:", ":k=v", "name:k=v,oops"):
        with pytest.raises(SystemExit, match="is not NAME:key=value"):
            parse_variants(bad)
