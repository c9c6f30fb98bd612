"""A re-entrant lock that hands itself to waiters in arrival order.

Why: the learner's training thread takes its lock once per transition and takes it again
microseconds after releasing it. CPython's locks let the releasing thread barge back in
before a woken waiter runs, so on a loaded machine the executor thread (parameter services,
the status/heartbeat timer) could wait for seconds: CI saw a 10 s ``set_parameters`` timeout
in the real-time soak. Here a release with waiters queued passes ownership to the oldest
waiter directly, so nobody waits behind more than one holding of each thread ahead of it.
"""
from __future__ import annotations

import threading
from collections import deque


class FairRLock:
    """Re-entrant, FIFO hand-off; ``with lock:`` like ``threading.RLock``."""

    def __init__(self) -> None:
        self._mutex = threading.Lock()
        self._owner: int | None = None
        self._depth = 0
        self._waiters: deque[tuple[int, threading.Lock]] = deque()

    def acquire(self) -> bool:
        me = threading.get_ident()
        with self._mutex:
            if self._owner == me:
                self._depth += 1
                return True
            if self._owner is None and not self._waiters:
                self._owner, self._depth = me, 1
                return True
            gate = threading.Lock()
            gate.acquire()
            self._waiters.append((me, gate))
        gate.acquire()          # released by the holder's release(), which made us the owner
        return True

    def release(self) -> None:
        with self._mutex:
            if self._owner != threading.get_ident():
                raise RuntimeError("FairRLock released by a thread that does not hold it")
            self._depth -= 1
            if self._depth:
                return
            if self._waiters:
                self._owner, gate = self._waiters.popleft()
                self._depth = 1
                gate.release()
            else:
                self._owner = None

    def __enter__(self) -> "FairRLock":
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
