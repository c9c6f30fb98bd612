"""Helpers for multi-process ROS 2 tests, run inside a loopback-only network namespace.

Why a namespace: DDS discovery multicasts on every interface, so ROS processes must never
run on the host network. ``make test`` runs pytest through ``tools/in_netns.sh`` (a fresh
``unshare --net`` with only ``lo``, multicast on, 224.0.0.0/4 routed to ``lo``). Tests
marked ``ros`` FAIL (not skip) outside such a namespace; see conftest.py.

Checking the namespace: use ``socket.if_nameindex()`` (or ``ip link`` / /proc/net/dev),
NOT ``/sys/class/net``: sysfs shows the interfaces of the namespace that *mounted* it, so
after a plain ``unshare --net`` (no new mount namespace) it still lists eth0 etc.

Fast DDS shared memory: participants also use /dev/shm, which is shared with the host, but
discovery is UDP multicast/unicast only, so participants in different network namespaces
never find each other (checked: talker and listener in two namespaces, same domain id,
never connect). So the namespace alone isolates, and only tests inside one namespace (one
pytest session, or xdist workers) can collide on a domain id; ``claim_domain_id`` prevents
that with per-namespace lock files.

rclpy pip wheels (ros-jazzy-rclpy): ``ros_wheels_bootstrapper.pth`` runs at *every*
interpreter start-up of the venv (not at ``import rclpy``): unless
``_ROS_WHEELS_BOOTSTRAP_COMPLETE`` is set it computes LD_LIBRARY_PATH (``<venv>/lib`` +
every ``site-packages/ros_*.libs``) and ``os.execve``s the same interpreter with
``sys.orig_argv`` (same pid, ~40 ms extra). Gotchas:
* children inherit both variables, so they start without a second exec; a child given a
  hand-built env must keep BOTH (or drop both): ``_ROS_WHEELS_BOOTSTRAP_COMPLETE=1``
  without the LD_LIBRARY_PATH makes ``import rclpy`` fail with missing ``librcl*.so``;
* ``python -S`` / ``-I`` skip .pth files, so no re-exec and rclpy cannot load;
* the exec happens before the script runs, so ``python - <<EOF`` and ``-c`` are fine, but
  anything done by sitecustomize before the .pth (rare) runs twice;
* a venv *other* than the one that set LD_LIBRARY_PATH inherits the guard and skips its
  own bootstrap: don't chain interpreters from different venvs.
"""
from __future__ import annotations

import fcntl
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterable, Mapping

REPO = Path(__file__).resolve().parents[1]
DOMAIN_MIN, DOMAIN_MAX = 1, 100
_LOCK_DIR = Path(tempfile.gettempdir()) / "gtmbmf_ros_domains"


# ----------------------------------------------------------------------------- namespace
def interfaces() -> list[str]:
    """Network interfaces of *this process's* network namespace."""
    return sorted(name for _, name in socket.if_nameindex())


def netns_problem() -> str | None:
    """None if we are in a loopback-only network namespace, else a clear explanation."""
    ifs = interfaces()
    if ifs != ["lo"]:
        return (f"ROS tests must run inside a loopback-only network namespace, but this "
                f"process sees interfaces {ifs}. DDS would multicast on the host network. "
                f"Run them via `make test` or `tools/in_netns.sh python -m pytest ...` "
                f"(unshare --net; ip link set lo up; ip link set lo multicast on; "
                f"ip route add 224.0.0.0/4 dev lo).")
    return None


def netns_id() -> str:
    try:
        return os.readlink("/proc/self/ns/net").strip("net:[]")
    except OSError:
        return "unknown"


# ----------------------------------------------------------------------------- domain ids
class DomainClaim:
    """An exclusively held ROS_DOMAIN_ID (flock on a per-namespace lock file)."""

    def __init__(self, domain_id: int, fd: int):
        self.domain_id, self._fd = domain_id, fd

    def release(self):
        if self._fd is not None:
            os.close(self._fd)  # closing drops the flock
            self._fd = None


_counter = [0]


def claim_domain_id() -> DomainClaim:
    """A ROS_DOMAIN_ID in 1..100 no other live test in this network namespace holds.

    Starts from (pid + counter) so consecutive tests and parallel workers spread out, so
    a late message from the previous test's processes cannot reach the next test.
    """
    _LOCK_DIR.mkdir(exist_ok=True)
    span = DOMAIN_MAX - DOMAIN_MIN + 1
    start = (os.getpid() * 7 + _counter[0]) % span
    _counter[0] += 1
    ns = netns_id()
    for k in range(span):
        did = DOMAIN_MIN + (start + k) % span
        fd = os.open(_LOCK_DIR / f"{ns}-{did}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return DomainClaim(did, fd)
    raise RuntimeError("no free ROS_DOMAIN_ID in 1..100")


def ros_environ(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for ROS child processes of one test."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    # Inside the loopback-only namespace both LOCALHOST and SUBNET work (SUBNET is the
    # Jazzy default; measured first-message latency ~0.1 s SUBNET, ~0.2 s LOCALHOST).
    # Keep the Makefile's choice (LOCALHOST) if set.
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    for k in ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS", "FASTRTPS_DEFAULT_PROFILES_FILE",
              "FASTDDS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION"):
        env.pop(k, None)
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
    pp = env.get("PYTHONPATH", "")
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + pp if pp else "")
    return env


# ----------------------------------------------------------------------------- processes
def kill_group(p: subprocess.Popen, grace: float = 3.0) -> int | None:
    """SIGINT the process group (rclpy shuts down cleanly), then SIGTERM, then SIGKILL."""
    if p.poll() is not None:
        return p.returncode
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            break
        try:
            return p.wait(wait)
        except subprocess.TimeoutExpired:
            continue
    return p.poll()


def wait_until(pred: Callable[[], object], timeout: float, interval: float = 0.02,
               msg: str | Callable[[], str] = "condition") -> object:
    """Poll ``pred`` until it returns something truthy (returned); TimeoutError after
    ``timeout`` s (``msg`` may be a callable, e.g. to attach process logs)."""
    deadline = time.monotonic() + timeout
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() >= deadline:
            m = msg() if callable(msg) else msg
            raise TimeoutError(f"timed out after {timeout:.1f}s waiting for {m}")
        time.sleep(interval)


class RosNet:
    """Per-test ROS context: a claimed domain id, its env, and spawned process groups."""

    def __init__(self, log_dir: Path | None = None):
        self._claim = claim_domain_id()
        self.domain_id = self._claim.domain_id
        self.env = ros_environ(self.domain_id)
        self.log_dir = Path(log_dir or tempfile.mkdtemp(prefix="rosnet-"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.procs: list[tuple[subprocess.Popen, Path]] = []

    # spawn ---------------------------------------------------------------
    def _popen(self, argv: list[str], env: Mapping[str, str] | None, name: str):
        full_env = dict(self.env)
        if env:
            full_env.update(env)
        log = self.log_dir / f"{len(self.procs):02d}-{name}.log"
        with open(log, "wb") as f:  # a file, not a pipe: a chatty child can never block
            p = subprocess.Popen(argv, env=full_env, cwd=REPO, stdin=subprocess.DEVNULL,
                                 stdout=f, stderr=subprocess.STDOUT,
                                 start_new_session=True)  # own process group
        self.procs.append((p, log))
        return p

    def spawn_node(self, module: str, args: Iterable[str] = (),
                   env: Mapping[str, str] | None = None) -> subprocess.Popen:
        """``python -m module *args`` in its own process group, output to a log file."""
        return self._popen([sys.executable, "-m", module, *map(str, args)], env,
                           module.rsplit(".", 1)[-1])

    def spawn_script(self, path: str | Path, args: Iterable[str] = (),
                     env: Mapping[str, str] | None = None) -> subprocess.Popen:
        """``python path *args`` (a helper script next to the tests)."""
        path = Path(path)
        return self._popen([sys.executable, str(path), *map(str, args)], env,
                           path.stem + "-" + "-".join(map(str, args))[:40])

    def spawn_code(self, code: str, args: Iterable[str] = (),
                   env: Mapping[str, str] | None = None, name: str = "code") -> subprocess.Popen:
        """``python -c code *args`` (sys.argv[1:] == args)."""
        return self._popen([sys.executable, "-c", code, *map(str, args)], env, name)

    # inspect -------------------------------------------------------------
    def output(self, p: subprocess.Popen) -> str:
        for q, log in self.procs:
            if q is p:
                return log.read_text(errors="replace")
        raise KeyError(p)

    def all_output(self) -> str:
        return "\n".join(f"----- {log.name} (rc={p.poll()}) -----\n"
                         + log.read_text(errors="replace") for p, log in self.procs)

    def wait_output(self, p: subprocess.Popen, text: str, timeout: float) -> str:
        """Wait until ``text`` appears in p's output; fails early if p exits first."""
        def pred():
            out = self.output(p)
            if text in out:
                return out
            if p.poll() is not None:
                raise AssertionError(f"process exited rc={p.returncode} before printing "
                                     f"{text!r}:\n{self.all_output()}")
            return None
        return wait_until(pred, timeout, msg=lambda: f"{text!r}\n{self.all_output()}")

    def close(self):
        for p, _ in reversed(self.procs):
            kill_group(p)
        self._claim.release()


def spawn_node(module: str, args: Iterable[str] = (), env: Mapping[str, str] | None = None
               ) -> subprocess.Popen:
    """Module-level variant (own process group, inherits stdout); the caller kills it
    with ``kill_group``. Prefer the ``ros_env`` fixture's ``spawn_node``."""
    return subprocess.Popen([sys.executable, "-m", module, *map(str, args)],
                            env=dict(env) if env is not None else None, cwd=REPO,
                            start_new_session=True)
