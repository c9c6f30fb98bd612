"""Paths from parameters cannot make a node write outside its configured directories.

The learner's out_dir is read-only at runtime and its file names are fixed (checkpoint.pt,
*.csv, curve.png): test_reliability_fuzz tries to set out_dir (and every other parameter) to a
path elsewhere and checks nothing appears there. The recorder's run_id is a folder name inside
record_dir: traversal (``../../x``), absolute paths, separators and hidden names are refused
before anything is created.
"""
from __future__ import annotations

import os

import pytest

from gtmbmf_ros.nodes.recorder import run_folder

BAD_RUN_IDS = ["../../escape", "..", ".", "/tmp/abs-run", "a/b", "a\\b", ".hidden", "x" * 200,
               "run\x00id", " run", "run/../../x", "~root"]


def test_run_id_must_be_a_plain_folder_name(tmp_path):
    root = tmp_path / "bags"
    assert run_folder(str(root), "run_20240101-120000") == root / "run_20240101-120000"
    assert run_folder(str(root), "exp-1.a_b") == root / "exp-1.a_b"
    for bad in BAD_RUN_IDS:
        with pytest.raises(ValueError, match="run_id"):
            run_folder(str(root), bad)
    root.mkdir()
    (tmp_path / "elsewhere").mkdir()
    os.symlink(tmp_path / "elsewhere", root / "linked")     # an existing link out
    with pytest.raises(ValueError, match="outside record_dir"):
        run_folder(str(root), "linked")


@pytest.mark.ros
def test_recorder_refuses_escaping_run_ids(ros_env, tmp_path):
    record_dir = tmp_path / "deep" / "bags"
    record_dir.mkdir(parents=True)
    cases = {"../../escape": tmp_path / "escape", str(tmp_path / "abs"): tmp_path / "abs"}
    procs = {rid: ros_env.spawn_node("gtmbmf_ros.nodes.recorder", [
        "--ros-args", "-p", f"record_dir:={record_dir}", "-p", f"run_id:={rid}"])
        for rid in cases}
    for rid, p in procs.items():
        assert p.wait(60) != 0, ros_env.output(p)
        out = ros_env.output(p)
        assert "refusing to start" in out and repr(rid) in out, out
        assert not cases[rid].exists(), f"{cases[rid]} was created"
    assert list(record_dir.iterdir()) == []
