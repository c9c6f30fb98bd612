"""ROS 2 params files, read and validated against every spec before anything starts.

One file feeds every node (``--ros-args --params-file``), the plain launcher and the
in-process trainer (``--config``)::

    /**:                      # every node reads this block
      ros__parameters:
        horizon: 10           # config fields (core.config) and node-only settings
    /sim:                     # one node's own block
      ros__parameters:
        lockstep: false

Every key is checked against the config fields and the node-only specs
(``core.node_params``), with the same ``ParamSpec.check`` the ROS parameter services use;
anything else (a typo, a value of the wrong type or out of range, a setting in the block of a
node that does not have it, an inconsistent ``stage``/``horizon``) is a ConfigError whose one
line names the key and the reason. Plain Python: the launcher uses it without rclpy.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .config import ROS_SHARED, Config, spec_by_name
from .node_params import NODES, node_only_owners
from .algos import learner_problem
from .schedule import Schedule
from .spec import ConfigError, ParamSpec

# Parameters rclpy declares on every node; a params file may set them.
BUILTIN = {
    "use_sim_time": ParamSpec("ros", "use_sim_time", bool, False, "Follow /clock (ROS)."),
    "start_type_description_service": ParamSpec(
        "ros", "start_type_description_service", bool, True,
        "Offer the type description service (ROS).", read_only=True),
}
PARAMS_KEY = "ros__parameters"


@dataclass
class RosParams:
    """A validated params file."""

    config: Config                                  # defaults + the /** block: the trainer's
    shared: dict[str, Any] = field(default_factory=dict)   # the /** block
    blocks: dict[str, dict[str, Any]] = field(default_factory=dict)   # '/sim', '/env0/sim'...

    def learner_config(self) -> Config:
        """The config the learner node runs with: defaults, the /** block, then the
        learner's own block (rcl applies a node's block over the wildcard's)."""
        cfg = Config()
        for name, value in {**self.shared, **self.block_for("learner")}.items():
            if name in spec_by_name():
                cfg.set_flat(name, value)
        return cfg

    def learner_stage(self) -> int | None:
        """The start ``stage`` the file gives the learner, or None."""
        return {**self.shared, **self.block_for("learner")}.get("stage")

    def block_for(self, node: str) -> dict[str, Any]:
        """The values of the blocks addressed to the node ``node`` by name, in file order
        (``/sim`` and ``sim``; namespaced ``/env0/sim`` blocks excluded)."""
        out: dict[str, Any] = {}
        for key, values in self.blocks.items():
            if key.strip("/") == node:
                out.update(values)
        return out


def read_yaml(path: str | Path) -> Any:
    """The YAML document of a config file; ConfigError if it is missing, unreadable, not
    YAML or empty."""
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"{p}: no such file")
    if p.is_dir():
        raise ConfigError(f"{p}: is a directory, not a params file")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot be read ({exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f" at line {where.line + 1}" if where is not None else ""
        raise ConfigError(f"{p}: not valid YAML{line}: {getattr(exc, 'problem', exc)}") from None
    if data is None or data == {}:
        raise ConfigError(f"{p}: empty params file")
    return data


def is_ros_params(data: Any) -> bool:
    return isinstance(data, dict) and any(isinstance(v, dict) and PARAMS_KEY in v
                                          for v in data.values())


def all_names() -> set[str]:
    names = set(spec_by_name()) | set(BUILTIN)
    for spec in NODES.values():
        names |= set(spec.own())
    return names


def _unknown(name: str) -> str:
    close = difflib.get_close_matches(name, sorted(all_names()), n=1)
    return f"{name}: unknown parameter" + (f" (did you mean {close[0]}?)" if close else "")


def check_ros_value(spec: ParamSpec, value: Any) -> str | None:
    """``spec.check`` plus what ROS itself refuses in a params file or ``-p``: an integer
    literal for a float parameter (rclpy declares the parameter as a double and rejects
    the integer override)."""
    if spec.type is float and isinstance(value, int) and not isinstance(value, bool):
        return f"{spec.name}: {value} is an integer; ROS needs a float here: write {value}.0"
    return spec.check(value)


def check_setting(name: str, value: Any, node: str | None = None,
                  strict_float: bool = False) -> str | None:
    """Why ``name: value`` cannot be given to ``node`` (None: to every node, as the /**
    block is), or None. A config field is checked with its field spec, a node-only setting
    with the spec of each node that has it."""
    check = check_ros_value if strict_float else (lambda s, v: s.check(v))
    fields = spec_by_name()
    if node is not None and node not in NODES:
        return f"{name}: there is no node {node!r} (nodes: {', '.join(sorted(NODES))})"
    if name in BUILTIN:
        return check(BUILTIN[name], value)
    if name in fields:
        if node is not None and not NODES[node].reads(name):
            readers = [n for n, s in NODES.items() if s.reads(name)]
            return (f"{name}: not a parameter of the {node} node (the {', '.join(readers)} "
                    "node reads it from the /** block)")
        return check(fields[name], value)
    owners = node_only_owners(name)
    if not owners:
        return _unknown(name)
    if node is not None and node not in owners:
        return f"{name}: not a parameter of the {node} node (a {', '.join(owners)} parameter)"
    for owner in ([node] if node else owners):
        reason = check(NODES[owner].own()[name], value)
        if reason:
            return reason
    return None


def _flatten(values: dict, prefix: str = "") -> dict[str, Any]:
    """ROS reads nested mappings as dotted names (``a: {b: 1}`` is ``a.b``)."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def block_node(key: str) -> str | None:
    """The node a block key addresses (``/sim``, ``sim``, ``/env0/sim`` -> ``sim``); None for
    a wildcard (``/**``, ``/*/sim``...), which may reach any node."""
    base = str(key).rstrip("/").rsplit("/", 1)[-1]
    return None if "*" in base else base


def parse_params(data: Any) -> RosParams:
    """Validate a whole params document; ConfigError (one line) on the first problem."""
    if not isinstance(data, dict) or not data:
        raise ConfigError("not a ROS params file (expected `/**:` with `ros__parameters:`)")
    cfg = Config()
    out = RosParams(cfg)
    for key, block in data.items():
        where = str(key)
        if not isinstance(block, dict) or PARAMS_KEY not in block:
            raise ConfigError(f"{where}: expected `{PARAMS_KEY}:` under the node name")
        extra = [k for k in block if k != PARAMS_KEY]
        if extra:
            raise ConfigError(f"{where}: unexpected key {extra[0]!r} next to {PARAMS_KEY}")
        values = block[PARAMS_KEY]
        if values is None:
            raise ConfigError(f"{where}: {PARAMS_KEY} has no value (write {{}} for none: ROS "
                              "refuses the file otherwise)")
        if not isinstance(values, dict):
            raise ConfigError(f"{where}: {PARAMS_KEY} must be a mapping of parameter names")
        node = block_node(where)
        if node is not None and node not in NODES:
            close = difflib.get_close_matches(node, list(NODES), n=1)
            raise ConfigError(f"{where}: no such node (nodes: {', '.join(sorted(NODES))})"
                              + (f"; did you mean /{close[0]}?" if close else ""))
        values = _flatten(values)
        for name, value in values.items():
            reason = check_setting(name, value, node, strict_float=True)
            if reason:
                raise ConfigError(f"{where}: {reason}")
        if where == ROS_SHARED:
            out.shared.update(values)
            for name, value in values.items():
                if name in spec_by_name():
                    cfg.set_flat(name, value)
        else:
            out.blocks[where] = values
    reason = check_start(out.learner_config(), out.learner_stage())
    if reason:
        raise ConfigError(reason)
    return out


def read_params_file(path: str | Path) -> RosParams:
    """Read and validate a ROS params file (see ``parse_params``)."""
    data = read_yaml(path)
    if not is_ros_params(data):
        raise ConfigError(f"{path}: not a ROS params file (expected `/**:` with "
                          "`ros__parameters:`)")
    try:
        return parse_params(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def check_ros_args(argv: list[str], node: str | None) -> None:
    """Validate what a node is started with (``--ros-args --params-file F -p name:=value``)
    as the launcher would: ConfigError (one line) for a params file it refuses, an unknown
    name (a typo) or a value that does not fit ``node``'s spec. A ``-p`` for a parameter of
    another node is left alone (one list of ``-p`` often goes to every node)."""
    in_ros, args = False, iter(argv)
    for arg in args:
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg == "--params-file":
            read_params_file(next(args, ""))
        elif in_ros and arg in ("-p", "--param"):
            item = next(args, "")
            name, _, text = item.partition(":=")
            target, _, name = name.rpartition(":")      # -p sim:lockstep:=false
            if target and target.strip("/").rsplit("/", 1)[-1] != node:
                continue
            try:
                value = yaml.safe_load(text)
            except yaml.YAMLError:
                continue                                  # rcl says what is wrong with it
            if name not in all_names():
                raise ConfigError(f"-p {item}: {_unknown(name)}")
            has = node in NODES and (name in NODES[node].own() or name in BUILTIN or (
                name in spec_by_name() and NODES[node].reads(name)))
            reason = check_setting(name, value, node, strict_float=True) if has else None
            if reason:
                raise ConfigError(f"-p {item}: {reason}")


def check_start(cfg: Config, stage: int | None) -> str | None:
    """Why the configured learner cannot run the algo, or why a start ``stage`` (the
    learner's) does not fit the configured horizon and algo, judged by the rule the learner
    applies to a live change, or None."""
    problem = learner_problem(cfg)
    if problem:
        return problem
    if stage is None:
        return None
    reason = Schedule(cfg.schedule).check(stage, cfg.schedule.horizon)
    return f"stage: {stage} with horizon {cfg.schedule.horizon}: {reason}" if reason else None
