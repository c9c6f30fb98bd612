"""Process entry-point plumbing shared by every node: init, spin, clean shutdown on signals."""
from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..core.docgen import node_usage
from ..core.node_params import NODES
from ..core.params_file import check_ros_args
from ..core.spec import ConfigError
from .stopping import StopSignals

EXIT_CONFIG = 2          # as the trainer and the launcher: the input was refused


def _one_line(text: str) -> str:
    """rcl's messages carry ', at /project/src/...c:NNN' source locations: drop them."""
    return re.sub(r",? at /\S+:\d+", "", " ".join(str(text).split()))


def non_ros_args(argv: list[str]) -> list[str]:
    """The arguments outside ``--ros-args ... [--]`` (rcl's own syntax)."""
    out, in_ros = [], False
    for arg in argv:
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--" and in_ros:
            in_ros = False
        elif not in_ros:
            out.append(arg)
    return out


def run_node(make: Callable[[], Node], args: list[str] | None = None,
             name: str | None = None) -> int:
    """Create the node and spin until SIGINT/SIGTERM/SIGHUP or until it sets ``exit_code``.

    Signals only set a flag (``stopping.StopSignals``, which also ends a process still alive
    30 s later): a KeyboardInterrupt must never land in the middle of a callback (a
    checkpoint or bag write). The loop then ends and the node's ``close()`` (final
    checkpoint, files) runs on every way out. A node ends its own run (the learner at
    ``total_steps``) by setting ``exit_code``. A params file or ``-p`` that the launcher would
    refuse (``core.params_file``), one ROS cannot parse, or a value the node's spec refuses
    stops the node before it starts: one line on stderr, exit 2.
    """
    argv = sys.argv if args is None else args
    who = name or (Path(argv[0]).stem if argv else "node")   # the node's spec name
    plain = non_ros_args(list(argv[1:]))
    if plain and plain[0] in ("-h", "--help") and who in NODES:
        sys.stdout.write(node_usage(who))
        return 0
    if plain:       # rclpy would ignore them: `learner --params-file f` ran on the defaults
        print(f"{who}: refusing to start: unexpected argument {plain[0]!r} (ROS arguments "
              "go after --ros-args, e.g. --ros-args --params-file FILE -p NAME:=VALUE; "
              "--help lists the parameters)", file=sys.stderr, flush=True)
        return EXIT_CONFIG
    try:
        check_ros_args(list(argv[1:]), who if who in NODES else None)
        # before rclpy.init: the threads DDS starts must inherit the signal block
        stop = StopSignals(who)
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except (ConfigError, _rclpy.RCLError) as exc:   # e.g. a params file rcl cannot parse
        print(f"{who}: refusing to start: {_one_line(exc)}", file=sys.stderr, flush=True)
        return EXIT_CONFIG
    node = None
    code = 0
    try:
        node = make()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.stopped and getattr(node, "exit_code", None) is None:
            executor.spin_once(timeout_sec=0.1)
        code = getattr(node, "exit_code", None) or 0
    except ConfigError as exc:
        print(f"{who}: refusing to start: {exc}", file=sys.stderr, flush=True)
        code = EXIT_CONFIG
    except ExternalShutdownException:
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close:
                close()
                if getattr(node, "close_failed", False) and code == 0:
                    code = 1
            node.destroy_node()
        rclpy.try_shutdown()
    return code
