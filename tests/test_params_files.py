"""The single source of every parameter: task files, README tables, dumps, validation.

* Each task's EFFECTIVE parameters (defaults + config/<task>.yaml) equal the values pinned in
  tests/data/effective/ (written once from c842707), so the same seed keeps its results.
* config/<task>.yaml holds only what differs from the defaults, each value with a comment.
* The README tables and ``docgen --dump`` come from the specs and are in sync with them.
* A params file or a value that does not fit the specs is refused with one line.
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from gtmbmf_ros.core import docgen
from gtmbmf_ros.core.config import Config, load_config, spec_by_name
from gtmbmf_ros.core.node_params import NODES
from gtmbmf_ros.core.params_file import parse_params, read_params_file
from gtmbmf_ros.core.spec import ConfigError

ROOT = Path(__file__).resolve().parents[1]
PINNED = sorted((ROOT / "tests" / "data" / "effective").glob("*.yaml"))
TASKS = sorted((ROOT / "config").glob("*.yaml"))
IDENTITY = {"env_id", "out_dir"}      # a task file always names its task, default or not


def _pinned(path: Path) -> dict:
    return {k.strip("/") or "**": v["ros__parameters"]
            for k, v in yaml.safe_load(path.read_text()).items()}


def _same(a, b) -> bool:
    """Equal values of the same type (1 and 1.0 are not the same parameter value)."""
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def effective_nodes(path: Path) -> dict[str, dict]:
    """Each node's node-only values for a task file: the spec defaults, then the file's
    node-only settings in the /** block, then the node's own block."""
    params = read_params_file(path)
    out = {}
    for name, node in NODES.items():
        own = node.own()
        values = {k: list(s.default) if isinstance(s.default, tuple) else s.default
                  for k, s in own.items()}
        values.update({k: v for k, v in params.shared.items() if k in own})
        values.update(params.block_for(name))
        out[name] = values
    return out


def test_pinned_data_covers_every_task():
    assert [p.name for p in PINNED] == [p.name for p in TASKS]


@pytest.mark.parametrize("pinned", PINNED, ids=lambda p: p.stem)
def test_effective_config_is_what_it_was(pinned):
    want = _pinned(pinned)
    task = ROOT / "config" / pinned.name
    got = load_config(task).flat()
    for name, value in want["**"].items():
        assert name in got, f"{name} disappeared from the config"
        assert _same(got[name], value), (name, got[name], value)
    defaults = Config().flat()
    for name in got.keys() - want["**"].keys():     # a field added later keeps its default
        assert _same(got[name], defaults[name]), (name, got[name], defaults[name])
    nodes = effective_nodes(task)
    for node in ("sim", "policy", "learner", "recorder"):
        for name, value in want[node].items():
            assert name in nodes[node], f"{node}: {name} disappeared"
            assert _same(nodes[node][name], value), (node, name, nodes[node][name], value)
        own = NODES[node].own()
        for name in nodes[node].keys() - want[node].keys():     # added later: its default
            default = own[name].default
            default = list(default) if isinstance(default, tuple) else default
            assert _same(nodes[node][name], default), (node, name, nodes[node][name], default)


@pytest.mark.parametrize("task", TASKS, ids=lambda p: p.stem)
def test_task_file_holds_only_what_differs_each_with_a_reason(task):
    text = task.read_text()
    params = read_params_file(task)
    defaults = Config().flat()
    for name, value in params.shared.items():
        if name in IDENTITY:
            continue
        default = defaults[name] if name in defaults else next(
            n.own()[name].default for n in NODES.values() if name in n.own())
        assert not _same(value, default), f"{task.name}: {name}: {value!r} is the default"
    for key, values in params.blocks.items():
        node = NODES[key.strip("/").rsplit("/", 1)[-1]]
        for name, value in values.items():
            assert not _same(value, node.own()[name].default), f"{key}: {name} is the default"
    # every value has a reason: an inline comment, or a comment line above its group
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if not re.match(r"^    \w+:", line) or "#" in line or \
                line.split(":")[0].strip() in IDENTITY:
            continue
        j = i - 1
        while j >= 0 and re.match(r"^    \w+:", lines[j]) and "#" not in lines[j]:
            j -= 1
        assert j >= 0 and lines[j].strip().startswith("#"), \
            f"{task.name}: {line.strip()} has no comment saying why"
    # and the docgen tables hold no copy of the tuned values any more
    assert not hasattr(docgen, "TASKS") and not hasattr(docgen, "NODE_BLOCKS")


def test_readme_tables_are_generated_from_the_specs():
    text = (ROOT / "README.md").read_text()
    assert docgen.README_BEGIN in text and docgen.README_END in text
    section = docgen.README_BEGIN + text.split(docgen.README_BEGIN, 1)[1].split(
        docgen.README_END, 1)[0] + docgen.README_END
    assert section == docgen.readme_section(), \
        "README parameter tables drifted: run python -m gtmbmf_ros.core.docgen --readme"
    for spec in spec_by_name().values():
        assert f"| `{spec.name}` | {spec.section} |" in section, spec.name
    for node in NODES.values():
        for spec in node.params + node.state:
            assert f"| `{spec.name}` | {node.name} | `" in section, spec.name


def test_readme_check_fails_on_drift(tmp_path):
    """The README test can fail: a stale row is found and --readme repairs it."""
    readme = tmp_path / "README.md"
    good = (ROOT / "README.md").read_text()
    readme.write_text(good.replace("Discount factor gamma.", "Discount factor."))
    assert docgen.update_readme(readme) is True
    assert readme.read_text() == good
    assert docgen.update_readme(readme) is False


@pytest.mark.parametrize("task", TASKS, ids=lambda p: p.stem)
def test_dump_is_a_params_file_of_the_same_run(task, tmp_path):
    dump = tmp_path / "dump.yaml"
    dump.write_text(docgen.dump(task))
    assert load_config(dump).flat() == load_config(task).flat()
    assert effective_nodes(dump) == effective_nodes(task)
    parsed = yaml.safe_load(dump.read_text())
    assert set(parsed["/**"]["ros__parameters"]) == set(spec_by_name())
    for name, node in NODES.items():
        if node.params:
            assert set(parsed[f"/{name}"]["ros__parameters"]) == {p.name for p in node.params}
    for name in read_params_file(task).shared:
        assert re.search(rf"^    {name}: .*# \(set by the file\)$", dump.read_text(), re.M), name


def test_node_defaults_are_declared_once():
    """Node modules take their node-only specs from core.node_params; no second copy in
    the launcher, the launch file or the doc generator."""
    from gtmbmf_ros import launch
    from gtmbmf_ros.core import config, node_params

    assert launch.POLICY_SEED_DEFAULT == node_params.node_param("policy", "policy_seed").default
    from gtmbmf_ros.nodes import params as ros_params

    # one way to declare: the specs, through declare()/declare_config()/declare_node_params()
    assert not hasattr(ros_params, "NodeParam") and not hasattr(config, "FieldSpec")
    for rel in ("gtmbmf_ros/nodes/sim.py", "gtmbmf_ros/nodes/policy.py",
                "gtmbmf_ros/nodes/recorder.py", "gtmbmf_ros/nodes/learner.py",
                "gtmbmf_ros/nodes/evaluator.py",
                "gtmbmf_ros/launch.py", "launch/train.launch.py", "gtmbmf_ros/core/docgen.py"):
        src = (ROOT / rel).read_text()
        assert "NodeParam(" not in src, rel
        assert "ParameterDescriptor(" not in src, rel
        # the only direct declaration: the learner's mirrored stage, from its spec
        for m in re.finditer(r"declare_parameter\((.*)", src):
            assert "LEARNER_STAGE" in m.group(1), (rel, m.group(0))
    # no line of the launcher or the doc generator pairs a node-only name with its default
    for rel in ("gtmbmf_ros/launch.py", "launch/train.launch.py", "gtmbmf_ros/core/docgen.py"):
        for line in (ROOT / rel).read_text().splitlines():
            for node in NODES.values():
                for spec in node.params:
                    if isinstance(spec.default, (bool, tuple)) or spec.default == "":
                        continue
                    literal = rf"{spec.name}.*[=:(,]\s*{re.escape(repr(spec.default))}\b"
                    assert not re.search(literal, line, re.I), (rel, line)


def test_spec_modules_need_no_rclpy():
    code = ("import sys; import gtmbmf_ros.launch, gtmbmf_ros.core.docgen, "
            "gtmbmf_ros.core.node_params, gtmbmf_ros.core.params_file; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rcl_interfaces', "
            "'torch')]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr


def test_adding_a_field_is_one_knob(monkeypatch):
    """A new dataclass knob is a parameter everywhere: spec, README row, params files."""
    import dataclasses

    from gtmbmf_ros.core import config

    @dataclasses.dataclass
    class Extra(config.TrainerConfig):
        device: str = config.knob("cpu", "torch device for the learner.", read_only=True)

    monkeypatch.setitem(config.SECTIONS, "trainer", Extra)
    monkeypatch.setattr(config.Config, "__init__", _config_init_with(Extra), raising=True)
    assert spec_by_name()["device"].default == "cpu"
    assert "| `device` | trainer | `cpu` |" in docgen.markdown_table()
    assert parse_params({"/**": {"ros__parameters": {"device": "cuda"}}}).config.trainer \
        .device == "cuda"


def _config_init_with(trainer_cls):
    original = Config.__init__

    def init(self, *a, **kw):
        original(self, *a, **kw)
        if not isinstance(self.trainer, trainer_cls):
            self.trainer = trainer_cls()
    return init


# -- refusals --------------------------------------------------------------------------------
def _doc(shared=None, **blocks):
    doc = {"/**": {"ros__parameters": shared or {}}}
    doc.update({f"/{k}": {"ros__parameters": v} for k, v in blocks.items()})
    return doc


@pytest.mark.parametrize("doc,reason", [
    (_doc({"horizn": 3}), r"^/\*\*: horizn: unknown parameter \(did you mean horizon\?\)$"),
    (_doc({"horizon": "ten"}), r"^/\*\*: horizon: expected int, got str$"),
    (_doc({"horizon": None}), r"horizon: empty value"),
    (_doc({"horizon": 99}), r"horizon: 99 is above the maximum 50"),
    (_doc({"actor_lr": 1}), r"actor_lr: 1 is an integer; ROS needs a float here"),
    (_doc({"stage": 3, "horizon": 10}), r"^stage: 3 with horizon 10: stage 3"),
    (_doc({"horizon": 10}, learner={"stage": 3}), r"^stage: 3 with horizon 10"),
    (_doc({"horizon": 3, "algo": "mpc", "stage": 1}), r"algo=mpc plans for ever"),
    (_doc(simm={"lockstep": False}), r"^/simm: no such node .*did you mean /sim\?$"),
    (_doc(sim={"horizon": 3}), r"^/sim: horizon: not a parameter of the sim node"),
    (_doc(policy={"lockstep": False}), r"^/policy: lockstep: not a parameter of the policy"),
    (_doc(sim={"lockstep": "no"}), r"^/sim: lockstep: expected bool, got str$"),
    (_doc({"lockstep": 1}), r"lockstep: expected bool, got int"),
    (_doc(recorder={"stamp": "wall"}), r"stamp: 'wall' is not one of auto, receive"),
    (_doc(learner={"prefill_bags": "a"}), r"prefill_bags: expected a list of strings"),
    ({"/sim": {"ros__parameters": None}}, r"^/sim: ros__parameters has no value"),
    ({"/sim": {"lockstep": True}}, r"^/sim: expected `ros__parameters:`"),
    ({"/sim": {"ros__parameters": {}, "extra": 1}}, r"^/sim: unexpected key 'extra'"),
    ({"/**": {"ros__parameters": {"qos": {"depth": 3}}}}, r"qos.depth: unknown parameter"),
])
def test_params_file_refused_with_one_line(doc, reason):
    with pytest.raises(ConfigError) as err:
        parse_params(doc)
    msg = str(err.value)
    assert "\n" not in msg and re.search(reason, msg), msg


def test_params_file_accepts_node_settings_and_namespaced_blocks():
    p = parse_params(_doc({"horizon": 3, "lockstep": False, "use_sim_time": True,
                           "stage": 2},
                          sim={"max_lag": 2, "seed": 4}, policy={"explore": False},
                          learner={"weights_every": 3}, recorder={"stamp": "receive"}))
    assert p.config.schedule.horizon == 3
    assert p.block_for("sim") == {"max_lag": 2, "seed": 4}
    assert parse_params({"/env0/sim": {"ros__parameters": {"max_lag": 2}},
                         "/**/policy": {"ros__parameters": {"explore": False}}}).blocks


@pytest.mark.parametrize("text,reason", [
    (None, "no such file"), ("", "empty params file"), ("# nothing\n", "empty params file"),
    ("/**: [", "not valid YAML at line 1"), ("- 1\n- 2\n", "not a ROS params file"),
])
def test_missing_empty_or_broken_file_refused(tmp_path, text, reason):
    path = tmp_path / "params.yaml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(f"{path}: {reason}")):
        read_params_file(path)


def test_trainer_reads_node_blocks_but_not_node_settings_on_the_command_line(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(_doc({"horizon": 3, "lockstep": False},
                                        sim={"max_lag": 2})))
    assert load_config(path).schedule.horizon == 3
    with pytest.raises(ConfigError, match="lockstep: a node-only parameter of the sim node"):
        load_config(None, {"lockstep": False})
    with pytest.raises(ConfigError, match=r"unknown field horizn \(did you mean horizon\?\)"):
        load_config(None, {"horizn": 3})


TRAINER_BAD = [
    (["--config", "{tmp}/typo.yaml"], "horizn: unknown parameter"),
    (["--config", "{tmp}/missing.yaml"], "missing.yaml: no such file"),
    (["--set", "horizon=ten"], "horizon: expected int, got str"),
]


@pytest.mark.parametrize("argv,reason", TRAINER_BAD, ids=[r for _, r in TRAINER_BAD])
def test_trainer_cli_exits_2_on_a_bad_config(tmp_path, argv, reason):
    (tmp_path / "typo.yaml").write_text("/**:\n  ros__parameters:\n    horizn: 3\n")
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "gtmbmf_ros.core.trainer", "--quiet", "--out",
                        str(out), *[a.format(tmp=tmp_path) for a in argv]],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    assert reason in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists()


# a shipped variant file is the bench run docs/results.md measured: its base file with the
# run's overrides (paper_bench --variants ...), nothing else but its out_dir
MEASURED_VARIANTS = {
    # item 6, "Session 28": paper_bench --variants "m8:..." (without
    # model_updates_per_step: "Session 25", without plan_overlap as well: "Sessions 16-17")
    "pendulum_sac": ("pendulum", {"learner": "sac", "plan_precision": "fast", "plan_every": 4,
                                  "label_memory": 4, "blend_horizon": 15,
                                  "plan_overlap": True, "model_updates_per_step": 8}),
    # "Session 21": --variants "sac:learner=sac,policy_delay=1"; that run also kept
    # target_noise 0.2, which SAC does not read (the only reader is DDPG's TD target)
    "half_cheetah_sac": ("half_cheetah", {"learner": "sac", "policy_delay": 1,
                                          "target_noise": 0.0}),
    # "Session 22: Hopper to 100k steps": --variants "sac:learner=sac,twin_critic=true,
    # policy_delay=1,actor_lr=0.0003,critic_lr=0.0003"
    "hopper_sac": ("hopper", {"learner": "sac", "twin_critic": True, "policy_delay": 1,
                              "actor_lr": 0.0003, "critic_lr": 0.0003}),
}


@pytest.mark.parametrize("variant", MEASURED_VARIANTS)
def test_a_variant_file_is_the_measured_run(variant):
    """A change to either file must show up here."""
    base, over = MEASURED_VARIANTS[variant]
    want = load_config(ROOT / "config" / f"{base}.yaml", over).flat()
    got = load_config(ROOT / "config" / f"{variant}.yaml").flat()
    assert got.pop("out_dir") == f"runs/{variant}"
    want.pop("out_dir")
    assert got == want
    assert effective_nodes(ROOT / "config" / f"{variant}.yaml") == \
        effective_nodes(ROOT / "config" / f"{base}.yaml")
