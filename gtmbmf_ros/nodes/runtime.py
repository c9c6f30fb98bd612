"""Process entry-point plumbing shared by every node: init, spin, clean shutdown on signals."""
from __future__ import annotations

import signal
import sys
import threading
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


def run_node(make: Callable[[], Node], args: list[str] | None = None) -> int:
    """Create the node and spin until SIGINT/SIGTERM or until it sets ``exit_code``.

    Signals only set a flag: a KeyboardInterrupt must never land in the middle of a callback
    (a checkpoint or bag write). The loop then ends and the node's ``close()`` (final
    checkpoint, files) runs on every way out. A node ends its own run (the learner at
    ``total_steps``) by setting ``exit_code``.
    """
    rclpy.init(args=sys.argv if args is None else args,
               signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = None
    code = 0
    try:
        node = make()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set() and getattr(node, "exit_code", None) is None:
            executor.spin_once(timeout_sec=0.1)
        code = getattr(node, "exit_code", None) or 0
    except ExternalShutdownException:
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
