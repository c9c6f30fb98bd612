"""``learner`` node: transitions in, a learning session, actor weights and status out.

A thin adapter around ``core.session.Session`` (the in-process trainer drives the same
object): callbacks decode, validate and enqueue; one training thread hands each transition to
the session, in arrival order, and publishes what the session says is due. With the session in
lockstep, every training transition is ``observe`` + one ``update()``, and each sim is held
back by its ``learner_progress`` so the lag stays bounded. With ``sources: [/env0, /env1, ...]``
one learner serves several sim+policy pairs: one buffer, one schedule, weights to every policy.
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
from ..core.seeding import seed_everything
from ..core.session import Session, SessionError, Transition, env_spaces, source_key
from ..envs import make_env
from ..wire import DropCounter, WireError, encode_status, load_schema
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
        try:
            self.session = Session(self.cfg, spaces, list(self.params["sources"]),
                                   prefill=self.params["prefill_bags"], log=log,
                                   weights_every=self.params["weights_every"])
        except (SessionError, ValueError) as exc:   # ValueError: e.g. device cuda, no CUDA
            log.fatal(f"refusing to start: {exc}")
            raise SystemExit(f"learner: refusing to start: {exc}") from None
        self.lock = FairRLock()     # executor callbacks are never starved by training
        self.exit_code: int | None = None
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
        s = self.schemas["transition"]
        for i, link in enumerate(self.links):
            self.create_subscription(s.msg_type(), topic(link.ns, s.topic),
                                     lambda msg, i=i: self.on_transition(i, msg),
                                     s.qos_profile())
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
        mine = {k: v for k, v in changes.items() if k in self.config_names or k == LEARNER_STAGE.name}
        if not mine:
            return None
        with self.lock:
            return self.session.set_params(mine)

    def _after_set(self, changes: dict) -> None:
        for name in [n for n in changes if n in self.params]:
            self.params[name] = changes[name]
            if name == "status_period":
                self.status_timer.timer_period_ns = int(changes[name] * 1e9)
            elif name == "weights_every":
                with self.lock:
                    self.session.weights_every = changes[name]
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
        """Training thread: one transition at a time, in arrival order."""
        while not self.stopping.is_set():
            try:
                source, t = self.inbox.get(timeout=0.1)
            except queue.Empty:
                continue
            try:
                with self.lock:
                    due = self.session.ingest(self.links[source].ns, t)
                self.carry_out(due)
            except Exception as exc:  # never die silently: report and stop (close() saves)
                self.get_logger().error(f"training failed: {exc!r}")
                self.exit_code = 1
                return

    def carry_out(self, due) -> None:
        """Do what the session said is due: checkpoint (written without the lock), weights,
        progress, mirrored parameters, the progress line, the end of the run."""
        if due.checkpoint is not None:
            self.session.save(due.checkpoint)
        if due.weights:
            self.publish_weights()
        if due.progress is not None:
            self.publish_progress(due.source)
        if due.schedule_changed:
            with self.lock:
                live = self.session.live()
            self.gate.mirror(live)
        if due.report:
            self.get_logger().info(due.report)
        if due.finished and self.params["exit_when_done"]:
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
        self.publish_progress()            # doubles as a heartbeat for sims that join late
        with self.lock:
            values = {**self.session.status(), "refused_params": self.gate.refused,
                      "inbox": self.inbox.qsize(), **self.drops.as_dict()}
            report = self.session.report()
        self.pub_status.publish(encode_status(values, "gtmbmf_ros/learner",
                                              stamp=self.get_clock().now().to_msg()))
        if report:
            self.get_logger().info(report)

    def close(self) -> None:
        """Stop training, then final checkpoint and plot, on every way out."""
        self.stopping.set()
        self.trainer.join(timeout=60)
        if self.cfg.trainer.checkpoint_every:
            with self.lock:
                payload = self.session.snapshot()
            self.session.save(payload, final=True)
        self.session.plot()


def main(args: list[str] | None = None) -> int:
    return run_node(LearnerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
