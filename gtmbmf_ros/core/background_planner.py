"""Imitation labels planned on a second thread, for a learner that trails a real-time robot.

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
"""
from __future__ import annotations

import copy
import queue
import threading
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


class BackgroundPlanner:
    """A planner thread for one agent; ``exchange`` is called by the training thread only."""

    def __init__(self, agent, seed: int) -> None:
        self.agent = agent
        # the worker's networks: the target pair and model for the terminal value and the
        # rollout, the online actor for policy-centred samples (SAC: its pi, no target)
        self.nets = {name: copy.deepcopy(getattr(agent, name)).requires_grad_(False)
                     for name in ("model", "actor", "critic_t")}
        self.nets["actor_t"] = (self.nets["actor"] if agent.sac else
                                copy.deepcopy(agent.actor_t).requires_grad_(False))
        self.gen = torch.Generator(device=agent.device).manual_seed(seed)
        self.rng = np.random.default_rng(seed)     # its states: the agent's draws stay its own
        self.plans = 0                   # labels delivered into the label memory
        self._idle = threading.Event()
        self._jobs: queue.Queue[PlanJob | None] = queue.Queue(maxsize=1)
        self._done: queue.Queue[tuple[torch.Tensor, torch.Tensor]] = queue.Queue()
        self._failed: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="planner", daemon=True)
        self._thread.start()

    # -- the training thread ----------------------------------------------------------------
    def exchange(self) -> None:
        """Between two updates: take finished labels (dropped if imitation has ended since
        the job), and if the worker is idle and the agent imitates, hand it the next job."""
        if self._failed is not None:
            raise RuntimeError(f"background planner failed: {self._failed!r}")
        a = self.agent
        while True:
            try:
                labels = self._done.get_nowait()
            except queue.Empty:
                break
            if a.schedule.imitating:
                a._remember_labels(labels, a.cfg.planner.label_memory)
                self.plans += 1
        if not (a.schedule.imitating and self._idle.is_set()):
            return
        self._idle.clear()
        for name in ("model", "actor", "critic_t") + (() if a.sac else ("actor_t",)):
            self.nets[name].load_state_dict(getattr(a, name).state_dict())
        pc = a.cfg.planner
        batch = a.buffer.sample(pc.plan_batch or a.cfg.learn.batch_size, self.rng, a.device)
        settings = PlannerSettings.from_config(a.cfg, a.schedule.horizon, a.low, a.high)
        self._jobs.put(PlanJob(batch.obs, settings, a.alpha))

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

    # -- the worker thread ------------------------------------------------------------------
    _stop = False

    def _work(self) -> None:
        try:
            while not self._stop:
                self._idle.set()
                job = self._jobs.get()
                if job is None or self._stop:
                    return
                n = self.nets
                value = (SoftStateValue(n["actor"], n["critic_t"], job.alpha)
                         if self.agent.sac else None)
                with torch.no_grad():
                    out = plan(job.states, job.settings, n["model"], n["actor"], n["actor_t"],
                               n["critic_t"], self.gen, value=value)
                self._done.put((job.states, out.action))
        except BaseException as exc:     # reported to the training thread by exchange()
            self._failed = exc
