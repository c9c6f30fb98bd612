"""tests/ci_skips.py: with CI set, a skip anywhere fails the run; without, it stays a skip."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
CASES = '''
import pytest
import importlib.util

def helper():
    pytest.skip("a helper gave up")

def test_runs():
    assert True

def test_skip_in_a_helper():
    helper()
    assert False, "never reached"

@pytest.mark.skipif(True, reason="marked")
def test_skipif():
    pass

def test_importorskip():
    pytest.importorskip("no_such_module_here")
'''
MODULE_SKIP = '''
import pytest
pytest.importorskip("no_such_module_here")

def test_never_collected():
    pass
'''


def run(tmp_path: Path, ci: str | None, cases: dict[str, str]) -> tuple[int, str]:
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "conftest.py").write_text(
        "from ci_skips import pytest_make_collect_report, pytest_runtest_makereport  # noqa\n")
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    if ci is not None:
        env["CI"] = ci
    env["PYTHONPATH"] = str(TESTS) + os.pathsep + env.get("PYTHONPATH", "")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-ra", "-p", "no:cacheprovider",
                        "--rootdir", str(tmp_path), str(tmp_path)], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    return r.returncode, r.stdout + r.stderr


@pytest.mark.parametrize("ci", ["true", "1"])
def test_on_ci_every_skip_fails(tmp_path, ci):
    rc, out = run(tmp_path, ci, {"test_cases.py": CASES})
    assert rc == 1, out
    # (a skipif is raised in the setup: reported as an error)
    assert out.rstrip().splitlines()[-1].startswith("2 failed, 1 passed, 1 error in"), out
    for reason in ("a helper gave up", "marked", "could not import 'no_such_module_here'"):
        assert f"skipped on CI: {reason}" in out, (reason, out)


def test_on_ci_a_module_skip_stops_the_run(tmp_path):
    rc, out = run(tmp_path, "true", {"test_module_skip.py": MODULE_SKIP,
                                     "test_cases.py": "def test_runs():\n    pass\n"})
    assert rc == 2 and "ERROR test_module_skip.py - skipped on CI: " in out, out


@pytest.mark.parametrize("ci", [None, "false", "0", ""])
def test_off_ci_skips_stay_skips(tmp_path, ci):
    rc, out = run(tmp_path, ci, {"test_cases.py": CASES, "test_module_skip.py": MODULE_SKIP})
    assert rc == 0, out
    assert out.rstrip().splitlines()[-1].startswith("1 passed, 4 skipped in"), out
