"""Stop signals for a node process: taken on one thread of ours, with a deadline.

SIGINT, SIGTERM and SIGHUP are blocked in the main thread before rclpy starts, so every thread
that rcl, Fast DDS and the node create afterwards inherits the block: no stop signal ever
interrupts a DDS thread's system call. (When one could, a SIGTERM that arrived while a policy
node was starting left it alive in futex waits for good, deaf to further signals.) The
watcher thread is the one thread that unblocks them, so the kernel delivers them there;
CPython's C-level handler writes the signal number to the wakeup pipe, the watcher reads it
and sets ``event``, and the main loop sees that between callbacks, so a signal never lands
inside a checkpoint or bag write. A few threads exist before the block (torch starts one on
import) and could also be chosen; their signals reach the same pipe. The Python-level handler
does nothing: it is there so that the disposition is not the default (terminate).

Not ``sigtimedwait``: CPython 3.11's returns an uninitialised siginfo, whose signal number can
read as SIGINT, when the process is stopped past its timeout (SIGSTOP / SIGCONT, as a
debugger or the reliability tests do), which ended a node that nobody asked to stop.

A process that has not ended ``grace_s`` after the first stop signal is stuck somewhere
(a node's ``close()`` takes well under a second for the pendulum, a few seconds for a full
MuJoCo replay buffer): the watcher says so in one line and ends it with ``os._exit``. Should
the watcher itself not get to run (the interpreter is finalising), ``alarm`` ends the process
a little later at kernel level: SIGALRM's default action needs no Python.
"""
from __future__ import annotations

import os
import select
import signal
import threading
import time

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)   # SIGHUP: the terminal closed
STOP_GRACE_S = 30.0          # from the first stop signal to a forced exit
ALARM_MARGIN_S = 5           # the kernel-level backstop fires this much after the grace


def _ignore(_signum, _frame) -> None:
    """Installed so that a stray thread's signal is not the default action (terminate):
    the wakeup pipe carries it to the watcher."""


class StopSignals:
    """``event`` is set by the first stop signal; later ones change nothing (Ctrl-C under a
    launcher arrives twice: from the terminal and from the launcher)."""

    def __init__(self, who: str, grace_s: float | None = None) -> None:
        self.who = who
        self.grace_s = STOP_GRACE_S if grace_s is None else grace_s
        self.event = threading.Event()
        self.signum: int | None = None
        signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        self._read, write = os.pipe()
        os.set_blocking(self._read, False)
        os.set_blocking(write, False)      # set_wakeup_fd requires it
        signal.set_wakeup_fd(write, warn_on_full_buffer=False)
        for sig in STOP_SIGNALS:
            signal.signal(sig, _ignore)
        # created after the block; it unblocks the signals for itself alone
        threading.Thread(target=self._watch, name="stop-signals", daemon=True).start()

    @property
    def stopped(self) -> bool:
        return self.event.is_set()

    def _next(self, timeout: float) -> int | None:
        """The first stop signal that reached the wakeup pipe within ``timeout`` s."""
        ready, _, _ = select.select([self._read], [], [], timeout)
        if not ready:
            return None
        try:
            got = os.read(self._read, 64)
        except BlockingIOError:
            return None
        wanted = [s for s in got if s in STOP_SIGNALS]
        return wanted[0] if wanted else None

    def _watch(self) -> None:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)   # the one taker
        deadline = None
        while True:
            wait = 0.25 if deadline is None else max(0.0, min(0.25, deadline - time.monotonic()))
            sig = self._next(wait)
            if sig is not None and self.signum is None:
                self.signum = sig
                deadline = time.monotonic() + self.grace_s
                signal.alarm(int(self.grace_s) + ALARM_MARGIN_S)
                self.event.set()
            if deadline is not None and time.monotonic() >= deadline:
                name = signal.Signals(self.signum).name
                os.write(2, f"{self.who}: still running {self.grace_s:g} s after {name}; "
                            "ending it now\n".encode())
                os._exit(128 + self.signum)
