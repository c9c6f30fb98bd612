"""``learner`` node: transitions in, a learning session, actor weights and status out.

A thin adapter around ``core.session.Session`` (the in-process trainer drives the same
object): callbacks decode, validate and enqueue; one training thread hands the transitions to
the session, in arrival order, and publishes what the session says is due.

Lockstep (default, for lockstep sims): every training transition is ``observe`` + one
``update()``, in arrival order (the in-process trainer's algorithm), and each sim is held back
by its ``learner_progress``. ``decoupled: true`` (real-time sims, robots): every transition
goes into the buffer as soon as the thread is between two updates, and updates run
continuously, at most one ``update()`` per ingested training transition; the actor goes out
every ``weights_every`` updates and at least every ``weights_period_s``. With ``sources:
[/env0, /env1, ...]`` one learner serves several sim+policy pairs: one buffer, one schedule,
weights to every policy.
"""
from __future__ import annotations

import queue
import threading
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from rclpy.node import Node

from ..core.config import Config, field_specs
from ..core.node_params import LEARNER_PARAMS, LEARNER_STAGE
from ..core.params_file import check_start
from ..core.seeding import seed_everything
from ..core.spec import ConfigError
from ..core.session import Due, Session, SessionError, Transition, env_spaces, source_key
from ..envs import make_env
from ..wire import DropCounter, WireError, load_schema, node_status
from .fairlock import FairRLock
from .params import ParamGate, declare_config, declare_node_params, descriptor
from .runtime import run_node


def topic(ns: str, name: str) -> str:
    return f"{ns.rstrip('/')}/{name}" if ns else name


@dataclass
class Link:
    """One sim+policy pair's outgoing topics."""
    ns: str
    progress: Any
    weights: Any


class LearnerNode(Node):
    def __init__(self) -> None:
        super().__init__("learner")
        self.cfg = Config()
        names = [s.name for s in field_specs()]
        self.config_names = set(names)
        declare_config(self, self.cfg, names)
        self.params = declare_node_params(self, LEARNER_PARAMS)
        self.declare_parameter(LEARNER_STAGE.name, LEARNER_STAGE.default,
                               descriptor(LEARNER_STAGE))
        tc = self.cfg.trainer
        seed_everything(tc.seed, tc.threads)
        env = make_env(tc.env_id)
        spaces = env_spaces(env)
        env.close()
        self.dims = {"obs_dim": spaces.obs_dim, "act_dim": spaces.act_dim}
        log = self.get_logger()
        p = self.params
        # a start stage (params file, -p) other than the default moves the schedule there;
        # the default leaves it where the run starts (a resumed run: its checkpoint's)
        start_stage = self.get_parameter(LEARNER_STAGE.name).value
        moves = start_stage != LEARNER_STAGE.default
        reason = check_start(self.cfg, start_stage) if moves else None
        if reason:
            raise ConfigError(reason)
        try:
            self.session = Session(
                self.cfg, spaces, list(p["sources"]), lockstep=not p["decoupled"],
                prefill=p["prefill_bags"], log=log, weights_every=p["weights_every"],
                weights_period_s=p["weights_period_s"] if p["decoupled"] else None,
                max_owed_updates=p["max_owed_updates"] if p["decoupled"] else 0,
                plan_async=p["plan_async"])
        except (SessionError, ValueError) as exc:   # ValueError: e.g. device cuda, no CUDA
            raise ConfigError(str(exc)) from None   # one line, exit 2 (run_node)
        if moves and start_stage != self.session.live()["stage"]:
            reason = self.session.set_params({LEARNER_STAGE.name: start_stage})
            if reason:
                raise ConfigError(f"stage: {start_stage}: {reason}")
        self.lock = FairRLock()     # executor callbacks are never starved by training
        # held from a transition's ingest until a schedule change it made is mirrored into the
        # parameters, and by the heartbeat's progress: nobody sees a count whose stage and H
        # a get_parameters would still answer with the old values
        self.handoff = threading.Lock()
        self.exit_code, self.finished = None, False     # exit_code ends run_node's spin
        self.drops = DropCounter(lambda m: log.warning(m))
        self.schemas = {n: load_schema(n) for n in ("transition", "learner_progress",
                                                    "actor_weights", "learner_status")}
        self.links = [self._link(ns) for ns in self.params["sources"]]
        self.gate = ParamGate(self, {p.name: p.check for p in LEARNER_PARAMS},
                              self._on_set, self._after_set)
        s = self.schemas["learner_status"]
        self.pub_status = self.create_publisher(s.msg_type(), s.topic, s.qos_profile())
        self.inbox: queue.Queue = queue.Queue(maxsize=self.params["inbox_size"])
        self.stopping = threading.Event()
        self.close_failed = False          # the final checkpoint could not be written
        s = self.schemas["transition"]
        self.transition_subs = [
            self.create_subscription(s.msg_type(), topic(link.ns, s.topic),
                                     lambda msg, i=i: self.on_transition(i, msg),
                                     s.qos_profile())
            for i, link in enumerate(self.links)]
        self.status_timer = self.create_timer(self.params["status_period"],
                                              self.publish_status)
        self.gate.mirror(self.session.live())
        self.publish_weights()
        self.publish_progress()
        self.trainer = threading.Thread(target=self.train_loop, name="train", daemon=True)
        self.trainer.start()
        live, a = self.session.live(), self.session.agent
        log.info(f"learner ready: {tc.env_id}, algo {self.cfg.schedule.algo}, sources "
                 f"{[source_key(n) for n in self.params['sources']]}, buffer {len(a.buffer)}, "
                 f"stage {live['stage']}, H {live['horizon']}")

    def _link(self, ns: str) -> Link:
        sp, sw = self.schemas["learner_progress"], self.schemas["actor_weights"]
        return Link(ns, self.create_publisher(sp.msg_type(), topic(ns, sp.topic),
                                              sp.qos_profile()),
                    self.create_publisher(sw.msg_type(), topic(ns, sw.topic), sw.qos_profile()))

    # -- parameters: the session validates the batch once; node-only ones stay here ------
    def _on_set(self, changes: dict) -> str | None:
        mine = {k: v for k, v in changes.items()
                if k in self.config_names or k == LEARNER_STAGE.name}
        if not mine:
            return None
        with self.lock:
            return self.session.set_params(mine)

    def _after_set(self, changes: dict) -> None:
        for name in [n for n in changes if n in self.params]:
            self.params[name] = changes[name]
            if name == "status_period":
                self.status_timer.timer_period_ns = int(changes[name] * 1e9)
            elif name == "weights_every" or (name in ("weights_period_s", "max_owed_updates")
                                             and self.params["decoupled"]):
                with self.lock:
                    setattr(self.session, name, changes[name])
        if {"stage", "horizon"} & set(changes):
            with self.lock:
                live = self.session.live()
            self.gate.mirror(live)      # H 0 in stage 2 also moved the stage

    # -- the hot path --------------------------------------------------------------------
    def on_transition(self, source: int, msg) -> None:
        """Executor thread: validate and hand over; the training thread does the rest."""
        try:
            t = self.schemas["transition"].decode(msg, self.dims)
        except WireError as exc:
            self.drops.drop("transition", exc)
            return
        big = self.params["max_abs_value"]
        if abs(t["reward"]) > big or any(np.abs(t[k]).max() > big
                                         for k in ("obs", "action", "next_obs")):
            self.drops.drop("transition", "range", f"a value beyond +-{big:g} (max_abs_value)")
            return
        try:
            self.inbox.put_nowait((source, Transition.from_wire(t)))
        except queue.Full:
            self.drops.drop("transition", "backlog", "learner inbox full")

    def train_loop(self) -> None:
        """Training thread: transitions in arrival order; decoupled, the updates in between."""
        step = self._decoupled_step if self.params["decoupled"] else self._lockstep_step
        while not self.stopping.is_set():
            try:
                step()
            except Exception as exc:  # never die silently: report and stop (close() saves)
                self.get_logger().error(f"training failed: {exc!r}")
                self.exit_code = 1
                return

    def _lockstep_step(self) -> None:
        try:
            source, t = self.inbox.get(timeout=0.1)
        except queue.Empty:
            return
        with self.handoff:
            with self.lock:
                due = self.session.ingest(self.links[source].ns, t)
            self._mirror_schedule(due)
        self.carry_out(due)

    def _decoupled_step(self) -> None:
        """Everything that arrived into the buffer, then one owed update."""
        items = []
        try:
            items.append(self.inbox.get(timeout=0.1 if self.session.owed == 0 else 0))
            while True:
                items.append(self.inbox.get_nowait())
        except queue.Empty:
            pass
        if items:
            with self.handoff:
                with self.lock:
                    dues = [self.session.ingest(self.links[i].ns, t) for i, t in items]
                self._mirror_schedule(*dues)
            ckpt = next((d.checkpoint for d in reversed(dues) if d.checkpoint), None)
            for due in dues:
                due.checkpoint = None               # the newest one is written once
                due.progress = None                 # and each source told once, below
                self.carry_out(due)
            if ckpt is not None:
                self.session.save(ckpt)
            for ns in dict.fromkeys(d.source for d in dues):
                self.publish_progress(ns)
        with self.lock:
            due = self.session.train_step()
        if due is not None or self.finished:
            self.carry_out(due or Due())

    def _mirror_schedule(self, *dues) -> None:
        """Mirror the live stage and H into the parameters once if any of ``dues`` changed
        them (and clear the flags, so carry_out does not mirror again)."""
        if not any(d.schedule_changed for d in dues):
            return
        for d in dues:
            d.schedule_changed = False
        with self.lock:
            live = self.session.live()
        self.gate.mirror(live)

    def carry_out(self, due) -> None:
        """Do what the session said is due: checkpoint (written without the lock), weights,
        progress, mirrored parameters, the progress line, the end of the run."""
        if due.checkpoint is not None:
            self.session.save(due.checkpoint)
        if due.weights:
            self.publish_weights()
        self._mirror_schedule(due)          # before the progress that reports its cause
        if due.progress is not None:
            self.publish_progress(due.source)
        if due.report:
            self.get_logger().info(due.report)
        if due.finished:
            self.finished = True
        # decoupled: the run ends once the updates owed to its transitions have run too
        if self.finished and self.params["exit_when_done"] and self.session.owed == 0:
            self.exit_code = 0

    # -- outputs -------------------------------------------------------------------------
    def publish_weights(self) -> None:
        with self.lock:
            w = self.session.actor_weights()
        msg = self.schemas["actor_weights"].encode({"version": w.version, "meta": w.meta,
                                                    "state": w.state})
        for link in self.links:
            link.weights.publish(msg)

    def publish_progress(self, only: str | None = None) -> None:
        # under the lock: the training thread and the heartbeat timer both publish, and a
        # sim must never see the count go back (it would take it for a learner restart)
        s = self.schemas["learner_progress"]
        with self.lock:
            for link in self.links:
                if only is None or link.ns == only:
                    values = asdict(self.session.progress(link.ns))
                    values["eval_due"] = int(values["eval_due"])
                    link.progress.publish(s.encode(values))

    def publish_status(self) -> None:
        with self.handoff:
            self.publish_progress()        # doubles as a heartbeat for sims that join late
        with self.lock:
            values = self.session.status()
            inbox = self.inbox.qsize()
            values.update({"refused_params": self.gate.refused, "inbox": inbox,
                           "backlog": values["backlog"] + inbox, **self.drops.as_dict()})
            report = self.session.report()
        self.pub_status.publish(node_status(self, values))
        if report:
            self.get_logger().info(report)

    def close(self) -> None:
        """Stop training, then final checkpoint and plot, on every way out."""
        # unsubscribe first: a real-time sim holds the robot once no learner listens, rather
        # than sending transitions into the inbox of a learner that no longer trains
        for sub in self.transition_subs:
            self.destroy_subscription(sub)
        self.stopping.set()
        self.trainer.join(timeout=60)
        self.session.close()
        if self.cfg.trainer.checkpoint_every:
            with self.lock:
                payload = self.session.snapshot()
            if not self.session.save(payload, final=True):
                self.close_failed = True      # run_node: exit status 1, not success
        self.session.plot()


def main(args: list[str] | None = None) -> int:
    return run_node(LearnerNode, args, name="learner")


if __name__ == "__main__":
    raise SystemExit(main())
