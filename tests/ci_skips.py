"""On CI a skip is a failure.

CI has rclpy, unshare and root, so nothing in this suite has a reason to skip there: a skip
would be a test not run and counted as if it had passed. With ``CI`` set (``.ci/run`` sets
it; so do GitHub Actions and GitLab) every skip, in a test or at collection, is reported as
a failure naming its reason. Without ``CI``, e.g. a venv without the ROS wheels, skips stay
skips (shown by ``-ra``).
"""
from __future__ import annotations

import os

import pytest


def on_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def _reason(longrepr) -> str:
    text = longrepr[2] if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)
    return text.removeprefix("Skipped: ")


def _fail(report) -> None:
    report.outcome = "failed"
    report.longrepr = (f"skipped on CI: {_reason(report.longrepr)}\n(CI has rclpy, unshare "
                       f"and root: this test must run there; see tests/ci_skips.py)")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if on_ci() and report.skipped and not hasattr(report, "wasxfail"):
        _fail(report)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    report = outcome.get_result()
    if on_ci() and report.skipped:
        _fail(report)
