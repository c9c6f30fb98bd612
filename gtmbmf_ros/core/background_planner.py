"""Imitation labels planned on a second thread: ``plan_async`` (a decoupled learner that
trails a real-time robot) and ``plan_overlap`` (any learner, reproducible).

On a CPU the planner is 50-70 % of an imitation-stage ``update()`` (pendulum, K 128 x 64
states), and a decoupled learner runs its updates one after another on one core while the
other core mostly waits. With ``plan_async`` the training thread never calls the planner:
between two updates it hands a worker thread a job (a copy of the networks as they are now,
``plan_batch`` replay states, the live planner settings) when the worker is idle, and takes
the labels of any job the worker finished into the agent's label memory. The actor's
imitation steps fit the newest ``label_memory`` plans, as they do synchronously, only those
plans are a few updates older and come as fast as the planner can make them instead of one
per ``plan_every`` actor steps.

The worker plans on its own copies, so the training thread can step the optimisers while it
plans; the copies are refreshed only while the worker waits for a job, so nothing is read
while it is written. Which update a label arrives at depends on thread timing: runs with it
are not reproducible to the bit (the decoupled learner's are not either), and lockstep
training never uses it.

``plan_overlap`` keeps the synchronous schedule of planner calls (one per ``plan_every``
actor steps, on that step's ``plan_batch`` minibatch states) but runs each call on the worker
while the training thread goes on: a call's labels are fitted at the next call's place, one
call late, and a stage's first call is planned in place. Hand-over and take-over happen at
fixed points of the update sequence and the worker draws from its own generator, so the same
seed gives the same run however the threads are scheduled; a checkpoint keeps the call in
flight (its labels and the worker's generator), so a resumed run goes on as the
uninterrupted one does.
"""
from __future__ import annotations

import copy
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np
import torch

from .networks import SoftStateValue
from .planner import PlannerSettings, plan


@dataclass
class PlanJob:
    """What the worker plans: start states and the settings at the live horizon."""

    states: torch.Tensor
    settings: PlannerSettings
    alpha: float            # SAC's temperature when the job was handed over (else nan)


class _Worker:
    """A planner thread with its own copies of the networks and its own generator. One job at
    a time: ``hand`` refreshes the copies and queues a job, so it must only be called while
    the worker is idle (nothing handed, or its result taken)."""

    def __init__(self, agent, seed: int) -> None:
        self.agent = agent
        # the worker's networks: the target pair and model for the terminal value and the
        # rollout, the online actor for policy-centred samples (SAC: its pi, no target)
        self.nets = {name: copy.deepcopy(getattr(agent, name)).requires_grad_(False)
                     for name in ("model", "actor", "critic_t")}
        self.nets["actor_t"] = (self.nets["actor"] if agent.sac else
                                copy.deepcopy(agent.actor_t).requires_grad_(False))
        self.gen = torch.Generator(device=agent.device).manual_seed(seed)
        self.idle = threading.Event()
        self._jobs: queue.Queue[PlanJob | None] = queue.Queue(maxsize=1)
        # (states, labels) per job, or the exception that ended the worker
        self.done: queue.Queue = queue.Queue()
        self.failed: BaseException | None = None
        self.calls, self.cpu_s = 0, 0.0     # planner calls made and their thread CPU time
        self._stop = False
        self._thread = threading.Thread(target=self._work, name="planner", daemon=True)
        self._thread.start()

    def hand(self, states: torch.Tensor) -> None:
        """Plan ``states`` on the networks as they are now, at the live settings."""
        a = self.agent
        self.idle.clear()
        for name in ("model", "actor", "critic_t") + (() if a.sac else ("actor_t",)):
            self.nets[name].load_state_dict(getattr(a, name).state_dict())
        settings = PlannerSettings.from_config(a.cfg, a.schedule.horizon, a.low, a.high)
        self._jobs.put(PlanJob(states, settings, a.alpha))

    def result(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The handed job's (states, labels), waiting for them; a failure is raised here."""
        out = self.done.get()
        if isinstance(out, BaseException):
            raise RuntimeError(f"background planner failed: {out!r}") from out
        return out

    def close(self) -> None:
        """Stop the worker (after the plan it is on) and wait for it."""
        self._stop = True
        try:
            self._jobs.put_nowait(None)
        except queue.Full:          # a job waits: the worker takes it, then sees the stop
            pass
        self._thread.join(timeout=30)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def _work(self) -> None:
        try:
            while not self._stop:
                self.idle.set()
                job = self._jobs.get()
                if job is None or self._stop:
                    return
                n = self.nets
                value = (SoftStateValue(n["actor"], n["critic_t"], job.alpha)
                         if self.agent.sac else None)
                t0 = time.thread_time()
                with torch.no_grad():
                    out = plan(job.states, job.settings, n["model"], n["actor"], n["actor_t"],
                               n["critic_t"], self.gen, value=value)
                self.calls += 1
                self.cpu_s += time.thread_time() - t0
                self.done.put((job.states, out.action))
        except BaseException as exc:     # reported to the training thread
            self.failed = exc
            self.done.put(exc)


class BackgroundPlanner:
    """plan_async: a planner thread for one agent; ``exchange`` is called by the training
    thread only."""

    def __init__(self, agent, seed: int) -> None:
        self.agent = agent
        self.worker = _Worker(agent, seed)
        self.rng = np.random.default_rng(seed)     # its states: the agent's draws stay its own
        self.plans = 0                   # labels delivered into the label memory

    # -- the training thread ----------------------------------------------------------------
    def exchange(self) -> None:
        """Between two updates: take finished labels (dropped if imitation has ended since
        the job), and if the worker is idle and the agent imitates, hand it the next job."""
        w, a = self.worker, self.agent
        if w.failed is not None:
            raise RuntimeError(f"background planner failed: {w.failed!r}")
        while True:
            try:
                labels = w.done.get_nowait()
            except queue.Empty:
                break
            if isinstance(labels, BaseException):
                raise RuntimeError(f"background planner failed: {labels!r}") from labels
            if a.schedule.imitating:
                a._remember_labels(labels, a.cfg.planner.label_memory)
                self.plans += 1
        if not (a.schedule.imitating and w.idle.is_set()):
            return
        pc = a.cfg.planner
        w.hand(a.buffer.sample(pc.plan_batch or a.cfg.learn.batch_size, self.rng,
                               a.device).obs)

    def close(self) -> None:
        self.worker.close()

    @property
    def alive(self) -> bool:
        return self.worker.alive


class OverlappedPlanner:
    """plan_overlap: the agent's planner calls, each run on the worker while the training
    thread goes on, its labels returned at the next call (see the module docstring)."""

    def __init__(self, agent, seed: int) -> None:
        self.worker = _Worker(agent, seed)
        self._out = False            # a job is handed and its result not taken
        self._ready: tuple[torch.Tensor, torch.Tensor] | None = None   # taken, not yet used

    def swap(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        """Hand the call on ``states``; return the previous call's (states, labels), or None
        when there is none (the stage's first call: the caller plans it itself)."""
        prev = self._take()
        self.worker.hand(states)
        self._out = True
        return prev

    def drop(self) -> None:
        """Imitation ended: the call in flight no longer applies."""
        self._take()

    def _take(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        if self._ready is not None:
            out, self._ready = self._ready, None
            return out
        if not self._out:
            return None
        self._out = False
        return self.worker.result()

    def state_dict(self) -> dict:
        """The call in flight, waited for (it stays the next one to be returned)."""
        self._ready = self._take()
        return {"gen": self.worker.gen.get_state(),
                "labels": None if self._ready is None else list(self._ready)}

    def load_state_dict(self, state: dict) -> None:
        self.drop()
        self.worker.gen.set_state(state["gen"])
        labels = state.get("labels")
        dev = self.worker.agent.device
        self._ready = None if labels is None else (labels[0].to(dev), labels[1].to(dev))

    def close(self) -> None:
        self.worker.close()

    @property
    def alive(self) -> bool:
        return self.worker.alive
