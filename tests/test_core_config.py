"""Config: documented, unique, validated, loadable from every shipped YAML file."""
from pathlib import Path

import pytest

from gtmbmf_ros.core.config import field_specs, from_dict, load_config

ROOT = Path(__file__).resolve().parents[1]


def test_every_field_documented_and_names_unique():
    specs = field_specs()
    names = [s.name for s in specs]
    assert len(names) == len(set(names))
    for s in specs:
        assert len(s.doc) > 10, s.name
        assert s.check(s.default) is None, s.name


@pytest.mark.parametrize("bad,msg", [
    ({"learn": {"batch_size": 0}}, "below the minimum"),
    ({"learn": {"gamma": 1.5}}, "above the maximum"),
    ({"learn": {"nope": 1}}, "unknown field"),
    ({"schedule": {"algo": "ppo"}}, "not one of"),
    ({"learn": {"batch_size": 2.5}}, "expected int"),
    ({"bogus": {}}, "unknown config section"),
])
def test_bad_values_refused_with_reason(bad, msg):
    with pytest.raises(ValueError, match=msg):
        from_dict(bad)


@pytest.mark.parametrize("path", sorted((ROOT / "config").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_configs_load(path):
    load_config(path)
