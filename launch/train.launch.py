"""ros2 launch gtmbmf_ros train.launch.py [params_file:=...] [record:=true] [pairs:=N]
                                          [evaluator:=true]

The ROS 2 launch equivalent of ``python -m gtmbmf_ros.launch`` (which pip-only machines use,
since ros2 launch has no wheels): learner, policy and sim with one params file, and the bag
recorder when record:=true.

pairs:=N (N >= 2): N sim+policy pairs in namespaces /env0 .. /env{N-1} and one learner with
``sources: [/env0, ...]``, exactly as ``python -m gtmbmf_ros.launch --pairs N`` (the seeds,
the params file's node blocks, the /clock remap and the per-pair recorders come from the same
helpers, ``gtmbmf_ros.launch.pair_namespaces / pair_seeds / node_block``). The nodes are
built in an OpaqueFunction because N is only known once the launch arguments are resolved.
The params file is validated first, against the same specs as the plain launcher and the
trainer: a typo or a bad value stops the launch with one line naming the key. A real-time sim
(``lockstep: false``) implies a decoupled learner unless the file sets ``decoupled``, with the
plain launcher's note or warning (``gtmbmf_ros.launch.realtime_learner``).
"""
from pathlib import Path

import yaml
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def _truthy(value: str) -> bool:
    return value.strip().lower() in ("1", "true", "yes", "on")


def _nodes(context):
    from gtmbmf_ros.core.params_file import read_params_file
    from gtmbmf_ros.launch import (MAX_PAIRS, for_node, node_block, pair_namespaces, pair_seeds,
                                   realtime_learner)

    params = LaunchConfiguration("params_file").perform(context)
    record = _truthy(LaunchConfiguration("record").perform(context))
    text = LaunchConfiguration("pairs").perform(context)
    if not text.strip().isdigit() or not 1 <= int(text) <= MAX_PAIRS:
        raise ValueError(f"pairs:= expects an integer in 1..{MAX_PAIRS}, got {text!r}")
    pairs = int(text)
    evaluator = _truthy(LaunchConfiguration("evaluator").perform(context))
    namespaces = pair_namespaces(pairs)
    read_params_file(params)       # ConfigError: one line naming the key and the reason
    doc = yaml.safe_load(Path(params).read_text()) or {}
    common = {"wait_for_recorder": True} if record else {}

    def node(executable: str, ns: str = "", values: dict | None = None,
             remappings: list | None = None) -> Node:
        extra = for_node(executable, {**common, **(values or {})})
        return Node(package="gtmbmf_ros", executable=executable, name=executable,
                    namespace=ns or None, parameters=[params, extra] if extra else [params],
                    remappings=remappings or [], output="screen", emulate_tty=True)

    learner, note = realtime_learner(doc, {}, params)
    actions = [LogInfo(msg=f"train.launch.py: {note}")] if note else []
    if record:
        for ns in namespaces:
            bags = str(Path("bags") / ns.strip("/")) if ns else "bags"
            remap = [("/clock", f"{ns}/clock"), ("learner_status", "/learner_status")] \
                if ns else []
            actions.append(node("recorder", ns, {"record_dir": bags}, remap))
    if pairs > 1:
        learner["sources"] = namespaces
    actions.append(node("learner", values=learner))
    if evaluator:     # off-robot evaluation (docs/realtime.md); with N pairs it follows /env0
        ns = namespaces[0]
        actions.append(node("evaluator", ns, node_block(doc, "evaluator") if ns else {},
                            [("learner_status", "/learner_status")] if ns else []))
    for i, ns in enumerate(namespaces):
        seeds = pair_seeds(doc, {}, i) if ns else {"sim": {}, "policy": {}}
        # a `/sim:` block matches only the node /sim: pass it to /env<i>/sim explicitly
        actions.append(node("policy", ns, {**(node_block(doc, "policy") if ns else {}),
                                           **seeds["policy"]}))
        actions.append(node("sim", ns, {**(node_block(doc, "sim") if ns else {}),
                                        **seeds["sim"]},
                            [("/clock", f"{ns}/clock")] if ns else []))
    return actions


def generate_launch_description() -> LaunchDescription:
    from gtmbmf_ros.launch import MAIN_PARAMS_FILE

    default_params = PathJoinSubstitution([FindPackageShare("gtmbmf_ros"), "config",
                                           MAIN_PARAMS_FILE])
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="ROS params file (shared /** block + per node)"),
        DeclareLaunchArgument("record", default_value="false",
                              description="record every loop topic to MCAP bags (one "
                              "recorder per pair)"),
        DeclareLaunchArgument("pairs", default_value="1",
                              description="sim+policy pairs: 1 = the root namespace, N >= 2 "
                              "= /env0 .. /env<N-1> feeding one learner"),
        DeclareLaunchArgument("evaluator", default_value="false",
                              description="also start the off-robot evaluator node "
                              "(evaluations on a simulated copy, no robot time)"),
        OpaqueFunction(function=_nodes),
    ])
