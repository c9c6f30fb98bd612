"""Packaging: package.xml, setup.py metadata, data paths, and that colcon accepts the package."""

from __future__ import annotations

import ast
import configparser
import os
import re
import runpy
import shutil
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import gtmbmf_ros
from gtmbmf_ros import _paths

ROOT = Path(__file__).resolve().parents[1]

# import name -> rosdep key (rosdistro's rosdep/*.yaml), for every third-party module the
# package or its tests import. ROS packages are their own key. A new import with no entry
# here fails test_package_xml: give it a key here and an exec_depend / test_depend.
ROSDEP_KEYS = {
    **{ros: ros for ros in (
        "rclpy", "ament_index_python", "std_msgs", "sensor_msgs", "diagnostic_msgs",
        "rcl_interfaces", "std_srvs", "rosgraph_msgs", "builtin_interfaces")},
    "numpy": "python3-numpy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
    "torch": "python3-torch",
    "gymnasium": "python3-gymnasium-pip",
    "mujoco": "python3-mujoco-pip",
    "rosbags": "python3-rosbags-pip",
    # rosdep has no key for mcap itself; this one's pip package depends on mcap
    "mcap": "mcap-ros2-support",
    "mcap_ros2": "mcap-ros2-support",
    "pytest": "python3-pytest",
}
# pytest.ini's `timeout` option needs the plugin, which no test imports
TEST_PLUGINS = {"python3-pytest-timeout"}


def third_party_imports(folder: Path, local: set[str] = frozenset()) -> dict[str, set[str]]:
    """Top-level names of every absolute import (module level or inside functions) in
    folder/**/*.py, stdlib, gtmbmf_ros and ``local`` modules left out -> the files."""
    found: dict[str, set[str]] = {}
    for path in sorted(folder.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text("utf-8"), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top in sys.stdlib_module_names or top == "gtmbmf_ros" or top in local:
                    continue
                found.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    return found


def wire_packages() -> set[str]:
    """ROS interface packages named by msg_schemas/*.yaml (imported by name at run time)."""
    types = set()
    for path in (ROOT / "msg_schemas").glob("*.yaml"):
        types |= set(re.findall(r"^\s*type:\s*([A-Za-z0-9_]+)/(?:msg|srv|action)/",
                                path.read_text("utf-8"), re.M))
    return types


def _keys(imports: dict[str, set[str]]) -> set[str]:
    unknown = {m: sorted(f) for m, f in imports.items() if m not in ROSDEP_KEYS}
    assert not unknown, f"imports with no rosdep key in ROSDEP_KEYS: {unknown}"
    return {ROSDEP_KEYS[m] for m in imports}


def expected_exec_depends() -> set[str]:
    return _keys(third_party_imports(ROOT / "gtmbmf_ros")) | wire_packages()


def expected_test_depends() -> set[str]:
    local = {p.stem for d in ("tests", "bench") for p in (ROOT / d).glob("*.py")}
    tests = _keys(third_party_imports(ROOT / "tests", local))
    return (tests - expected_exec_depends()) | TEST_PLUGINS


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
    assert {e.text for e in root.findall("exec_depend")} == expected_exec_depends()
    assert {e.text for e in root.findall("test_depend")} == expected_test_depends()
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
    assert set(extras) == {"ros-wheels", "bags", "box2d", "test", "bench"}
    # LunarLanderContinuous: gymnasium's own extra at gymnasium's pinned version
    assert extras["box2d"] == ["gymnasium[box2d]==1.4.0"]
    # the bench extra pins torch: stable-baselines3 alone would pull the newest (CUDA) build
    assert "stable-baselines3" in extras["bench"] and "torch==2.13.0" in extras["bench"]
    assert "mcap-ros2-support" in extras["test"] and "mcap-ros2-support" not in extras["bags"]
    assert "pytest-timeout" in extras["test"]


def _dist(req: str) -> str:
    """'gymnasium[mujoco]==1.4.0' -> 'gymnasium' (normalised as pip compares names)."""
    name = re.split(r"[\[=<>!~; ]", req.strip(), maxsplit=1)[0]
    return re.sub(r"[-_.]+", "-", name).lower()


def _constraints() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text("utf-8").splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        m = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==([A-Za-z0-9.+!-]+)", line)
        assert m, f"constraints.txt: not an exact pin: {line!r}"
        assert _dist(m[1]) not in pins, f"constraints.txt pins {m[1]} twice"
        pins[_dist(m[1])] = m[2]
    return pins


def test_every_dependency_is_pinned_in_constraints():
    """What setup.py asks for, and all of the tested venv beneath it, has one exact version in
    constraints.txt (`make venv` applies it to every pip call); where setup.py itself says
    ==, the two agree."""
    pins = _constraints()
    kw = _setup_call()
    reqs = ast.literal_eval(kw["install_requires"])
    for extra in ast.literal_eval(kw["extras_require"]).values():
        reqs += extra
    reqs += ["torch", "pip", "setuptools", "wheel"]  # installed by the Makefile itself
    for req in reqs:
        assert _dist(req) in pins, f"{req} (setup.py / Makefile) is not pinned in constraints.txt"
        if "==" in req:
            assert req.split("==")[1] == pins[_dist(req)], (req, pins[_dist(req)])
    # no local build label: TORCH_PIP_ARGS may choose the build, the version stays 2.13.0
    assert pins["torch"] == "2.13.0"


def test_installed_versions_match_constraints():
    """The venv running the tests is the pinned one (a stale venv fails here, not later)."""
    from importlib import metadata

    pins = _constraints()
    names = ["numpy", "pyyaml", "gymnasium", "mujoco", "matplotlib", "tqdm", "pytest",
             "pytest-timeout", "colcon-core"]
    try:
        import rosbags  # noqa: F401  (the bags extra)
        names += ["rosbags", "mcap", "mcap-ros2-support"]
    except ImportError:
        pass
    try:
        metadata.version("Box2D")   # the box2d extra (make venv installs it)
        names += ["Box2D", "pygame-ce"]
    except metadata.PackageNotFoundError:
        pass
    for name in names:
        if name in ("numpy", "pyyaml") and not _in_venv(metadata.distribution(name)):
            continue  # a sourced ROS 2's own copy (--system-site-packages), by design
        assert metadata.version(name) == pins.get(_dist(name)), f"{name}: installed vs constraints.txt"
    assert metadata.version("torch").split("+")[0] == pins["torch"]


def _in_venv(dist) -> bool:
    return Path(dist.locate_file("")).resolve().is_relative_to(Path(sys.prefix).resolve())


def test_pytest_timeout_is_active(pytestconfig):
    """pytest.ini's per-test timeout is in force: a hang fails the test instead of the CI run."""
    assert pytestconfig.pluginmanager.hasplugin("timeout")
    assert float(pytestconfig.getini("timeout")) > 0


def test_setup_cfg_script_dir():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    assert cfg["develop"]["script_dir"] == "$base/lib/gtmbmf_ros"
    assert cfg["install"]["install_scripts"] == "$base/lib/gtmbmf_ros"
    marker = ROOT / "resource" / "gtmbmf_ros"
    assert marker.is_file() and marker.stat().st_size == 0


# ----------------------------------------------------------------- the venv as an ament prefix
def _ament_tool() -> dict:
    return runpy.run_path(str(ROOT / "tools" / "ament_prefix.py"))


def _console_scripts() -> dict[str, str]:
    scripts = ast.literal_eval(_setup_call()["entry_points"])["console_scripts"]
    return dict((part.strip() for part in s.split("=", 1)) for s in scripts)


def _executables(prefix: Path) -> dict[str, Path]:
    """What `ros2 run gtmbmf_ros <name>` can start: executable files under
    <prefix>/lib/gtmbmf_ros (the search ros2pkg's get_executable_paths does)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(prefix / "lib" / "gtmbmf_ros"):
        dirnames[:] = [d for d in dirnames if not d.startswith(".")]
        for name in filenames:
            path = Path(dirpath) / name
            if os.access(path, os.X_OK):
                out[name] = path
    return out


def test_venv_is_an_ament_prefix(monkeypatch):
    """After `make venv`, ament_index_python (what ros2 run / ros2 launch / ros2 pkg use) finds
    gtmbmf_ros in the venv: marker, share/ with package.xml, launch/, config/, msg_schemas/,
    and every console script as lib/gtmbmf_ros/<name>."""
    prefix = Path(sys.prefix)
    left = _ament_tool()["problems"](prefix)
    assert not left, "the venv is not a complete ament prefix (run `make venv`):\n" + \
        "\n".join(left)
    from ament_index_python.packages import (get_package_prefix,
                                             get_package_share_directory, get_resource)

    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert Path(get_package_prefix("gtmbmf_ros")) == prefix
    assert get_resource("packages", "gtmbmf_ros") == ("", str(prefix))
    share = Path(get_package_share_directory("gtmbmf_ros"))
    assert share == prefix / "share" / "gtmbmf_ros"
    assert (share / "package.xml").samefile(ROOT / "package.xml")
    for sub in ("config", "msg_schemas", "launch"):
        pattern = "*.py" if sub == "launch" else "*.yaml"
        want = sorted(p.name for p in (ROOT / sub).glob(pattern))
        assert want and sorted(p.name for p in (share / sub).iterdir()) == want, sub
        assert all((share / sub / n).samefile(ROOT / sub / n) for n in want)
    # `ros2 launch gtmbmf_ros train.launch.py` walks share/ (not following folder links)
    found = [Path(root, n) for root, _, files in os.walk(share) for n in files
             if n == "train.launch.py"]
    assert found == [share / "launch" / "train.launch.py"]
    exes = _executables(prefix)
    assert set(exes) == set(_console_scripts())
    for name, path in exes.items():
        shebang = path.read_text("utf-8").splitlines()[0]
        assert shebang.startswith("#!") and Path(shebang[2:].strip()).parent == prefix / "bin", \
            (name, shebang)


def test_ament_prefix_tool_updates_and_checks(tmp_path):
    """The layout follows setup.py: a removed data file's link goes, --check names what is
    missing, a file in the way is never replaced."""
    tool = _ament_tool()
    prefix = tmp_path / "venv"
    (prefix / "bin").mkdir(parents=True)
    for name in _console_scripts():
        (prefix / "bin" / name).write_text("#!/bin/sh\n")
    assert tool["main"](["--check", str(prefix)]) == 1
    assert tool["main"]([str(prefix)]) == 0 and tool["problems"](prefix) == []
    assert tool["build"](prefix) == []  # idempotent
    stale = prefix / "share" / "gtmbmf_ros" / "config" / "gone.yaml"
    stale.symlink_to(ROOT / "config" / "gone.yaml")
    assert any("stale" in p for p in tool["problems"](prefix))
    assert tool["main"]([str(prefix)]) == 0 and not stale.is_symlink()
    dropped = prefix / "share" / "gtmbmf_ros" / "old_folder"  # a data folder setup.py dropped
    dropped.mkdir()
    (dropped / "x.yaml").symlink_to(ROOT / "config" / "pendulum.yaml")
    assert tool["main"](["--check", str(prefix)]) == 1
    assert tool["main"]([str(prefix)]) == 0 and not dropped.exists()
    (prefix / "lib" / "gtmbmf_ros" / "sim").unlink()
    (prefix / "lib" / "gtmbmf_ros" / "sim").write_text("mine")
    assert tool["main"]([str(prefix)]) == 1
    assert (prefix / "lib" / "gtmbmf_ros" / "sim").read_text() == "mine"


def test_activate_and_setup_bash_export_ament_prefix_path(tmp_path):
    """`source .venv/bin/activate` (or `source .venv/setup.bash`) puts the venv first on
    AMENT_PREFIX_PATH once; `deactivate` restores what was there."""
    prefix = Path(sys.prefix)
    script = f"""
        set -u
        unset AMENT_PREFIX_PATH
        . {prefix}/bin/activate; echo "A=$AMENT_PREFIX_PATH"
        . {prefix}/setup.bash; echo "B=$AMENT_PREFIX_PATH"
        deactivate; echo "C=${{AMENT_PREFIX_PATH-unset}}"
        export AMENT_PREFIX_PATH=/opt/ros/jazzy
        . {prefix}/bin/activate; echo "D=$AMENT_PREFIX_PATH"
        deactivate; echo "E=$AMENT_PREFIX_PATH"
        . {prefix}/setup.bash; . {prefix}/setup.bash; echo "F=$AMENT_PREFIX_PATH"
    """
    out = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=60,
                         env={"PATH": os.environ["PATH"], "HOME": str(tmp_path)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [
        f"A={prefix}", f"B={prefix}", "C=unset", f"D={prefix}:/opt/ros/jazzy",
        "E=/opt/ros/jazzy", f"F={prefix}:/opt/ros/jazzy"]


# `ros2 run gtmbmf_ros <exe> ARGS` without ros2cli: the same index lookup, then exec
ROS2_RUN = """
import os, sys
from ament_index_python.packages import get_package_prefix
exe = os.path.join(get_package_prefix("gtmbmf_ros"), "lib", "gtmbmf_ros", sys.argv[1])
os.execv(exe, [exe] + sys.argv[2:])
"""


@pytest.mark.ros
@pytest.mark.slow
def test_ros2_run_starts_every_node_from_the_venv(ros_env, tmp_path):
    """With only `source .venv/setup.bash`, sim, policy, learner, recorder and evaluator
    start from lib/gtmbmf_ros, join the graph, and stop cleanly (exit 0) on SIGINT, as after
    ros2 run."""
    import rosnet
    from probe import Probe

    prefix = Path(sys.prefix)
    env = {k: v for k, v in ros_env.env.items() if k != "AMENT_PREFIX_PATH"}
    args = {"sim": [], "policy": [], "learner": ["-p", f"out_dir:={tmp_path / 'run'}"],
            "recorder": ["-p", f"record_dir:={tmp_path / 'bags'}"],
            "evaluator": ["-p", f"out_dir:={tmp_path / 'evaluator'}"]}
    procs = {}
    probe = None
    try:
        for name, extra in args.items():
            cmd = (f". {prefix}/setup.bash && exec {sys.executable} -c '{ROS2_RUN}' {name} "
                   + " ".join(["--ros-args", *extra]))
            log = open(tmp_path / f"{name}.log", "wb")
            procs[name] = (subprocess.Popen(["bash", "-c", cmd], env=env, cwd=tmp_path,
                                            stdin=subprocess.DEVNULL, stdout=log,
                                            stderr=subprocess.STDOUT, start_new_session=True),
                           log)
        probe = Probe(ros_env.domain_id)

        def logs():
            return "\n".join(f"--- {n} rc={p.poll()}\n" + (tmp_path / f"{n}.log").read_text(
                errors="replace") for n, (p, _) in procs.items())

        def all_up():
            dead = [n for n, (p, _) in procs.items() if p.poll() is not None]
            assert not dead, f"{dead} exited early:\n{logs()}"
            return set(args) <= set(probe.node.get_node_names())
        rosnet.wait_until(all_up, timeout=180, interval=0.2, msg=lambda: "all five nodes in "
                          f"the graph; seen {probe.node.get_node_names()}\n{logs()}")
        for p, _ in procs.values():
            os.killpg(p.pid, signal.SIGINT)
        codes = {n: p.wait(120) for n, (p, _) in procs.items()}
        assert codes == dict.fromkeys(args, 0), logs()
    finally:
        if probe is not None:
            probe.close()
        for p, log in procs.values():
            rosnet.kill_group(p)
            log.close()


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
    assert set(run_line.split(":", 1)[1].split()) == expected_exec_depends()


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
                           "LogInfo": type("LogInfo", (Rec,), {}),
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


def test_ros_launch_file_pairs(monkeypatch, tmp_path):
    """pairs:=N builds N namespaced sim+policy pairs (and recorders) like gtmbmf_ros.launch."""
    import runpy

    import yaml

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
    # a params file with node blocks (the shipped ones have none that differ from defaults)
    doc = yaml.safe_load((ROOT / "config" / "pendulum.yaml").read_text())
    doc["/sim"] = {"ros__parameters": {"max_lag": 3}}
    doc["/policy"] = {"ros__parameters": {"explore": False}}
    params = str(tmp_path / "params.yaml")
    Path(params).write_text(yaml.safe_dump(doc))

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
        assert sim["seed"] == i * plain.SEED_STRIDE and sim["max_lag"] == 3
        assert pol["explore"] is False and "explore" not in sim and "max_lag" not in pol
        assert sim["wait_for_recorder"] is True
        assert pol["policy_seed"] == plain.POLICY_SEED_DEFAULT + i
        assert sim_remap == [("/clock", f"{ns}/clock")]
        assert f"seed:={sim['seed']}" in plan[f"sim{ns}"]
        assert f"policy_seed:={pol['policy_seed']}" in plan[f"policy{ns}"]
        assert by[("recorder", ns)][1] == [("/clock", f"{ns}/clock"),
                                          ("learner_status", "/learner_status")]


def test_ros_launch_file_realtime_sim_decouples_the_learner(monkeypatch, tmp_path):
    """The launch file and the plain launcher agree: a real-time sim and no `decoupled` in
    the file give the learner decoupled: true and a note; decoupled: false is kept, warned."""
    import runpy

    import yaml

    from gtmbmf_ros import launch as plain

    _fake_launch_modules(monkeypatch)
    mod = runpy.run_path(str(ROOT / "launch" / "train.launch.py"))
    opaque = next(e for e in mod["generate_launch_description"]().args[0]
                  if type(e).__name__ == "OpaqueFunction")
    doc = yaml.safe_load((ROOT / "config" / "pendulum.yaml").read_text())

    def run(pairs: int, **blocks):
        path = tmp_path / f"params{len(list(tmp_path.iterdir()))}.yaml"
        path.write_text(yaml.safe_dump({**doc, **{f"/{n}": {"ros__parameters": v}
                                                  for n, v in blocks.items()}}))
        out = opaque.kw["function"]({"params_file": str(path), "record": "false",
                                     "pairs": str(pairs), "evaluator": "false"})
        notes = [a.kw["msg"] for a in out if type(a).__name__ == "LogInfo"]
        learner = next(a for a in out if type(a).__name__ == "Node"
                       and a.kw["executable"] == "learner")
        extra = learner.kw["parameters"][1:]
        cmd = dict(plain.plan_graph(path, {}, pairs))["learner"]
        return (extra[0] if extra else {}), notes, cmd

    for pairs in (1, 2):
        extra, notes, cmd = run(pairs, sim={"lockstep": False})
        assert extra.get("decoupled") is True and "decoupled:=true" in cmd
        assert len(notes) == 1 and "the learner runs decoupled" in notes[0], notes
    extra, notes, cmd = run(1, sim={"lockstep": False}, learner={"decoupled": False})
    assert "decoupled" not in extra and not any("decoupled" in a for a in cmd)
    assert len(notes) == 1 and "warning:" in notes[0] and "is not decoupled" in notes[0]
    extra, notes, cmd = run(1)                                  # lockstep: unchanged
    assert extra == {} and notes == [] and not any("decoupled" in a for a in cmd)
