"""Shared fixtures. ROS tests: mark them ``@pytest.mark.ros`` and use ``ros_env``.

* Outside a loopback-only network namespace every ``ros`` test (and every user of
  ``ros_env``) FAILS with an explanation: DDS must never multicast on the host network.
  ``make test`` always runs pytest through tools/in_netns.sh.
* Without rclpy installed (a venv built without the ROS extras) they are skipped; on CI
  (``CI`` set) every skip is a failure instead (tests/ci_skips.py).
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))  # `import rosnet` from tests
import rosnet  # noqa: E402
from ci_skips import pytest_make_collect_report, pytest_runtest_makereport  # noqa: E402,F401


def _ros_gate():
    problem = rosnet.netns_problem()
    if problem:
        pytest.fail(problem, pytrace=False)
    if importlib.util.find_spec("rclpy") is None:
        pytest.skip("rclpy is not installed (venv without the ROS wheels / sourced ROS 2)")


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Every test starts on one torch intra-op thread, as the trainer and the nodes run
    (``threads``' default). torch's own default is a thread per core: with two pytest-xdist
    workers on two cores the small layers of these tests wait on each other's thread pools
    (tests/test_bench_model_fit.py beside another busy process: 91 s on two threads, 5 s on
    one), and a test's arithmetic would depend on whether an in-process trainer (which sets
    one thread for good) ran before it in the same worker."""
    torch.set_num_threads(1)
    yield


@pytest.fixture(autouse=True)
def _ros_marker_gate(request):
    if request.node.get_closest_marker("ros") is not None:
        _ros_gate()


@pytest.fixture
def ros_env(tmp_path):
    """A ``rosnet.RosNet``: unique ROS_DOMAIN_ID (1..100, locked per namespace),
    ``.env`` for children, ``.spawn_node(module, args, env)``, ``.spawn_code(code, args)``,
    ``.wait_output(p, text, timeout)``; all spawned process groups are killed on teardown."""
    _ros_gate()
    net = rosnet.RosNet(log_dir=tmp_path / "ros_logs")
    try:
        yield net
    finally:
        net.close()
