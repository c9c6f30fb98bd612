"""Packaging: package.xml, setup.py metadata, data paths, and that colcon accepts the package."""

from __future__ import annotations

import ast
import configparser
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import gtmbmf_ros
from gtmbmf_ros import _paths

ROOT = Path(__file__).resolve().parents[1]

EXEC_DEPENDS = {
    "rclpy",
    "std_msgs",
    "sensor_msgs",
    "diagnostic_msgs",
    "rcl_interfaces",
    "std_srvs",
    "rosgraph_msgs",
    "builtin_interfaces",
    "python3-numpy",
    "python3-yaml",
}


def _package_xml():
    return ET.parse(ROOT / "package.xml").getroot()


def _setup_call():
    """The keyword arguments of the setup(...) call in setup.py, as AST nodes."""
    tree = ast.parse((ROOT / "setup.py").read_text("utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "setup":
            return {kw.arg: kw.value for kw in node.keywords}
    raise AssertionError("no setup(...) call in setup.py")


def test_package_xml():
    root = _package_xml()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "gtmbmf_ros"
    assert root.findtext("version") == gtmbmf_ros.__version__
    assert root.findtext("license") == "Apache-2.0"
    assert root.find("maintainer") is not None and root.find("maintainer").get("email")
    assert {e.text for e in root.findall("exec_depend")} == EXEC_DEPENDS
    assert {e.text for e in root.findall("test_depend")} == {"python3-pytest"}
    assert root.findtext("export/build_type") == "ament_python"


def test_setup_py_metadata():
    kw = _setup_call()
    scripts = ast.literal_eval(kw["entry_points"])["console_scripts"]
    names = {s.split("=")[0].strip(): s.split("=")[1].strip() for s in scripts}
    for exe in ("sim", "policy", "learner", "recorder", "evaluator"):
        assert names[exe] == f"gtmbmf_ros.nodes.{exe}:main"
    assert names["gtmbmf-launch"] == "gtmbmf_ros.launch:main"
    assert names["gtmbmf-train"] == "gtmbmf_ros.core.trainer:main"
    assert names["gtmbmf-bag"] == "gtmbmf_ros.bagtool:main"
    reqs = ast.literal_eval(kw["install_requires"])
    assert not any(r.split("=")[0].split("[")[0].strip().lower() in ("torch", "rclpy") for r in reqs)
    assert "gymnasium[mujoco]==1.4.0" in reqs and "mujoco==4.0.1" in reqs
    extras = ast.literal_eval(kw["extras_require"])
    assert set(extras) == {"ros-wheels", "bags", "test"}


def test_setup_cfg_script_dir():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    assert cfg["develop"]["script_dir"] == "$base/lib/gtmbmf_ros"
    assert cfg["install"]["install_scripts"] == "$base/lib/gtmbmf_ros"
    marker = ROOT / "resource" / "gtmbmf_ros"
    assert marker.is_file() and marker.stat().st_size == 0


def test_share_dir_source_tree(tmp_path):
    for sub in ("msg_schemas", "config"):
        if (ROOT / sub).is_dir():
            assert _paths.share_dir(sub) == ROOT / sub
    with pytest.raises(FileNotFoundError, match="no_such_folder"):
        _paths.share_dir("no_such_folder")
    assert _paths.package_file("envs/pendulum.xml").is_file()


def _colcon_cmd():
    """colcon next to the running interpreter (the project venv), else on PATH."""
    exe = Path(sys.executable).with_name("colcon")
    if exe.is_file():
        return [str(exe)]
    found = shutil.which("colcon")
    return [found] if found else None


def test_colcon_accepts_package(tmp_path):
    cmd = _colcon_cmd()
    if cmd is None:
        pytest.fail(
            "colcon is not installed in this environment; it is part of requirements.txt "
            "(colcon-core, colcon-ros, colcon-package-information). Run `make venv`."
        )
    ws = tmp_path / "ws"
    (ws / "src").mkdir(parents=True)
    (ws / "src" / "gtmbmf_ros").symlink_to(ROOT, target_is_directory=True)
    env = dict(os.environ, COLCON_HOME=str(tmp_path / "colcon_home"))
    common = dict(cwd=ws, env=env, capture_output=True, text=True, timeout=120)
    out = subprocess.run(
        cmd + ["--log-base", str(tmp_path / "log"), "list", "--base-paths", "src"], **common
    )
    assert out.returncode == 0, out.stderr
    rows = [line.split("\t") for line in out.stdout.strip().splitlines()]
    assert rows == [["gtmbmf_ros", "src/gtmbmf_ros", "(ros.ament_python)"]], out.stdout
    info = subprocess.run(
        cmd + ["--log-base", str(tmp_path / "log"), "info", "--base-paths", "src", "gtmbmf_ros"],
        **common,
    )
    assert info.returncode == 0, info.stderr
    assert "type: ros.ament_python" in info.stdout
    run_line = next(line for line in info.stdout.splitlines() if line.strip().startswith("run:"))
    assert set(run_line.split(":", 1)[1].split()) == EXEC_DEPENDS


def test_ros_launch_file_names_our_executables():
    """ros2 launch has no wheels here: check the launch file's structure, not its run."""
    import ast
    import re
    root = Path(__file__).resolve().parents[1]
    src = (root / "launch" / "train.launch.py").read_text()
    ast.parse(src)
    setup = (root / "setup.py").read_text()
    for exe in ("learner", "policy", "sim", "recorder"):
        assert f'node("{exe}"' in src
        assert re.search(rf"\b{exe} = gtmbmf_ros\.nodes\.{exe}:main", setup), exe
    assert 'DeclareLaunchArgument("record"' in src and 'DeclareLaunchArgument("params_file"' in src


def _fake_launch_modules(monkeypatch):
    """Minimal stand-ins for the launch / launch_ros classes the launch file uses, so its
    OpaqueFunction can be run here (no ros2 launch wheels); they record their arguments."""
    import types

    class Rec:
        def __init__(self, *args, **kw):
            self.args, self.kw = args, kw

    class LaunchConfiguration(Rec):
        def perform(self, context):
            return context[self.args[0]]

    mods = {
        "launch": {"LaunchDescription": type("LaunchDescription", (Rec,), {})},
        "launch.actions": {"DeclareLaunchArgument": type("DeclareLaunchArgument", (Rec,), {}),
                           "OpaqueFunction": type("OpaqueFunction", (Rec,), {})},
        "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration,
                                 "PathJoinSubstitution": type("PathJoinSubstitution", (Rec,), {})},
        "launch_ros": {},
        "launch_ros.actions": {"Node": type("Node", (Rec,), {})},
        "launch_ros.substitutions": {"FindPackageShare": type("FindPackageShare", (Rec,), {})},
    }
    for name, attrs in mods.items():
        mod = types.ModuleType(name)
        mod.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, mod)


def test_ros_launch_file_pairs(monkeypatch):
    """pairs:=N builds N namespaced sim+policy pairs (and recorders) like gtmbmf_ros.launch."""
    import runpy

    from gtmbmf_ros import launch as plain

    _fake_launch_modules(monkeypatch)
    src = (ROOT / "launch" / "train.launch.py").read_text()
    assert "OpaqueFunction(function=_nodes)" in src and 'DeclareLaunchArgument("pairs"' in src
    mod = runpy.run_path(str(ROOT / "launch" / "train.launch.py"))
    ld = mod["generate_launch_description"]()
    entities = ld.args[0]
    assert {e.args[0] for e in entities if type(e).__name__ == "DeclareLaunchArgument"} == \
        {"params_file", "record", "pairs", "evaluator"}
    opaque = next(e for e in entities if type(e).__name__ == "OpaqueFunction")
    params = str(ROOT / "config" / "pendulum.yaml")

    def nodes(pairs, record, evaluator="false"):
        ctx = {"params_file": params, "record": record, "pairs": str(pairs),
               "evaluator": evaluator}
        return [(n.kw["executable"], n.kw["namespace"], n.kw["parameters"],
                 n.kw["remappings"]) for n in opaque.kw["function"](ctx)]

    one = nodes(1, "false")
    assert [(e, ns) for e, ns, _, _ in one] == [("learner", None), ("policy", None),
                                                ("sim", None)]
    assert all(p == [params] and r == [] for _, _, p, r in one)
    assert [(e, ns) for e, ns, _, _ in nodes(1, "false", "true")] == [
        ("learner", None), ("evaluator", None), ("policy", None), ("sim", None)]
    assert [(e, ns, r) for e, ns, _, r in nodes(2, "false", "true")][1] == \
        ("evaluator", "/env0", [("learner_status", "/learner_status")])
    three = nodes(3, "true")
    assert [(e, ns) for e, ns, _, _ in three] == [
        ("recorder", "/env0"), ("recorder", "/env1"), ("recorder", "/env2"), ("learner", None),
        ("policy", "/env0"), ("sim", "/env0"), ("policy", "/env1"), ("sim", "/env1"),
        ("policy", "/env2"), ("sim", "/env2")]
    by = {(e, ns): (p[1], r) for e, ns, p, r in three}
    assert by[("learner", None)][0]["sources"] == ["/env0", "/env1", "/env2"]
    # the same seeds, node blocks and remaps as the plain launcher's plan
    plan = dict(plain.plan_graph(Path(params), {}, 3, record=True))
    for i, ns in enumerate(["/env0", "/env1", "/env2"]):
        sim, sim_remap = by[("sim", ns)]
        pol, _ = by[("policy", ns)]
        assert sim["seed"] == i * plain.SEED_STRIDE and sim["lockstep"] is True
        assert sim["wait_for_recorder"] is True
        assert pol["policy_seed"] == plain.POLICY_SEED_DEFAULT + i
        assert sim_remap == [("/clock", f"{ns}/clock")]
        assert f"seed:={sim['seed']}" in plan[f"sim{ns}"]
        assert f"policy_seed:={pol['policy_seed']}" in plan[f"policy{ns}"]
        assert by[("recorder", ns)][1] == [("/clock", f"{ns}/clock"),
                                          ("learner_status", "/learner_status")]
