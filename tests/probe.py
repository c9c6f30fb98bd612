"""An in-test rclpy participant: subscribes to topics, records decoded messages, calls
parameter services. Lives in its own rclpy Context so tests stay independent."""
from __future__ import annotations

import threading
import time
from typing import Any, Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from gtmbmf_ros.wire import WireError, decode_status, load_schema


class Probe:
    def __init__(self, domain_id: int, name: str = "probe") -> None:
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Node(name, context=self.ctx)
        self.exec = SingleThreadedExecutor(context=self.ctx)
        self.exec.add_node(self.node)
        self.lock = threading.Lock()
        self.got: dict[str, list] = {}
        self.stamps: dict[str, list[int]] = {}     # publisher's clock, ns, per message
        self.not_before: dict[str, int] = {}       # see forget()
        self.subscribed: set[str] = set()
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop and self.ctx.ok():
            self.exec.spin_once(timeout_sec=0.05)

    def listen(self, schema: str, dims: dict | None = None, topic: str | None = None,
               status: bool = False) -> None:
        s = load_schema(schema)
        self.subscribed.add(topic or s.topic)

        def cb(msg, info, key=topic or s.topic):
            stamp = int(info["source_timestamp"])
            try:
                value = decode_status(msg) if status else s.decode(msg, dims) \
                    if dims is not None else msg
            except WireError as exc:        # e.g. our own malformed test messages
                key, value = key + "/errors", exc.cause
            with self.lock:
                if stamp < self.not_before.get(key, 0):
                    return
                self.got.setdefault(key, []).append(value)
                self.stamps.setdefault(key, []).append(stamp)
        self.node.create_subscription(s.msg_type(), topic or s.topic, cb, s.qos_profile())

    def hold_sim(self, ns: str = "") -> None:
        """Subscribe to everything a sim publishes in ``ns``: with the probe named
        ``recorder`` and the sim's ``wait_for_recorder: true``, the sim starts only once this
        probe is subscribed, so the probe sees the run from its first message."""
        for name in ("observation", "reward", "episode", "joint_states", "transition"):
            topic = f"{ns}/{name}" if ns else name
            if topic not in self.subscribed:
                self.listen(name, topic=topic)

    def publisher(self, schema: str, topic: str | None = None):
        s = load_schema(schema)
        return self.node.create_publisher(s.msg_type(), topic or s.topic, s.qos_profile())

    def messages(self, key: str, since: int | None = None, before: int | None = None) -> list:
        """Recorded messages under ``key``, in arrival order; ``since`` / ``before``: only
        those published at or after / before that time (``time.time_ns()``: the source
        timestamp is the publisher's wall clock, the same clock on this machine)."""
        with self.lock:
            got = self.got.get(key, [])
            if since is None and before is None:
                return list(got)
            lo, hi = since or 0, before if before is not None else float("inf")
            return [m for m, t in zip(got, self.stamps.get(key, [])) if lo <= t < hi]

    def forget(self, *keys: str) -> int:
        """Drop what ``keys`` recorded, and from now on ignore messages published before
        now that are still on their way (a killed node's last ones): what is recorded
        next under ``keys`` was published after this call. Returns now (ns)."""
        now = time.time_ns()
        with self.lock:
            for k in keys:
                self.got.pop(k, None)
                self.stamps.pop(k, None)
                self.not_before[k] = now
        return now

    def wait_for(self, pred: Callable[[], Any], timeout: float, what: str,
                 seen: Callable[[], Any] | None = None) -> Any:
        """Poll ``pred`` until truthy (returned); after ``timeout`` s a TimeoutError says
        what was awaited and, with ``seen``, what was seen instead."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            value = pred()
            if value:
                return value
            time.sleep(0.05)
        value = pred()
        if value:
            return value
        raise TimeoutError(f"timed out after {timeout} s waiting for {what}"
                           + (f"; seen: {seen()}" if seen is not None else ""))

    def set_params(self, node: str, values: dict[str, Any], timeout: float = 60.0):
        """What `ros2 param set` does: call <node>/set_parameters; returns the results."""
        from rcl_interfaces.srv import SetParameters
        client = self.node.create_client(SetParameters, f"{node}/set_parameters")
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"{node}/set_parameters not available")
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                for k, v in values.items()])
        return self._call(client, req, timeout).results

    def set_params_atomically(self, node: str, values: dict[str, Any], timeout: float = 60.0):
        from rcl_interfaces.srv import SetParametersAtomically
        client = self.node.create_client(SetParametersAtomically,
                                         f"{node}/set_parameters_atomically")
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"{node}/set_parameters_atomically not available")
        req = SetParametersAtomically.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        return self._call(client, req, timeout).result

    def get_params(self, node: str, names: list[str], timeout: float = 60.0) -> dict:
        from rcl_interfaces.srv import GetParameters
        client = self.node.create_client(GetParameters, f"{node}/get_parameters")
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"{node}/get_parameters not available")
        res = self._call(client, GetParameters.Request(names=names), timeout)
        return {n: Parameter.from_parameter_msg(
            __import__("rcl_interfaces.msg").msg.Parameter(name=n, value=v)).value
            for n, v in zip(names, res.values)}

    def call(self, srv_type, name: str, request, timeout: float = 60.0):
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"{name} not available")
        return self._call(client, request, timeout)

    def _call(self, client, request, timeout: float):
        future = client.call_async(request)
        end = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > end:
                raise TimeoutError(f"service call {client.srv_name} timed out")
            time.sleep(0.01)
        return future.result()

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=5)
        self.node.destroy_node()
        self.ctx.try_shutdown()
