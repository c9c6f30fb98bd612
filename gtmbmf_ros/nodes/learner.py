"""``learner`` node: transitions in, GT-Mb-Mf updates, actor weights and status out.

Every training transition becomes ``Agent.observe`` + ``Agent.update`` (the in-process
trainer's updates per env step); each sim is held back by its ``learner_progress`` so the lag
stays bounded. Callbacks only validate and enqueue; training runs in its own thread, so
parameter services answer while it trains. With ``sources: [/env0, /env1, ...]`` one learner
serves several sim+policy pairs: per-source episode bookkeeping, one replay buffer, one
schedule that counts finished training episodes from all sources, weights to every policy.
"""
from __future__ import annotations

import copy
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.node import Node

from ..core.agent import Agent
from ..core.bookkeeping import SourceState, check_sequence
from ..core.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from ..core.config import Config, field_specs, spec_by_name, to_dict
from ..core.episodes import Episode, EpisodePlan
from ..core.node_params import LEARNER_PARAMS, LEARNER_STAGE
from ..core.policy import actor_meta
from ..core.results import plot_learning_curve
from ..core.schedule import STAGE_NAMES
from ..core.seeding import seed_everything
from ..core.trainer import env_spaces, run_logs
from ..envs import make_env
from ..wire import DropCounter, WireError, encode_status, load_schema
from .fairlock import FairRLock
from .params import ParamGate, config_checks, declare_config, declare_node_params, descriptor
from .runtime import run_node

def topic(ns: str, name: str) -> str:
    return f"{ns.rstrip('/')}/{name}" if ns else name


@dataclass
class Source:
    """One sim+policy pair: its stream state, its episode plan, its outgoing topics."""

    ns: str
    plan: EpisodePlan
    pub_progress: Any
    pub_weights: Any
    state: SourceState = field(default_factory=SourceState)
    restarts: int = 0          # times this source's seq went back (the sim restarted)


class LearnerNode(Node):
    def __init__(self) -> None:
        super().__init__("learner")
        self.cfg = Config()
        names = [s.name for s in field_specs()]
        declare_config(self, self.cfg, names)
        self.p = declare_node_params(self, LEARNER_PARAMS)
        self.declare_parameter("stage", LEARNER_STAGE.default, descriptor(LEARNER_STAGE))
        tc = self.cfg.trainer
        seed_everything(tc.seed, tc.threads)
        env = make_env(tc.env_id)
        obs_dim, act_dim, low, high = env_spaces(env)
        env.close()
        self.dims = {"obs_dim": obs_dim, "act_dim": act_dim}
        try:
            self.agent = Agent(obs_dim, act_dim, low, high, self.cfg, seed=tc.seed)
        except ValueError as exc:   # e.g. device=cuda on a machine without CUDA
            raise SystemExit(f"learner: refusing to start: {exc}") from None
        self.lock = FairRLock()     # executor callbacks are never starved by training
        self.out = Path(tc.out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.ckpt_path = self.out / "checkpoint.pt"
        self._remove_stale_temps()
        self.weights_version = 0
        self.eval_return = float("nan")
        self.exit_code: int | None = None
        self.pending_ckpt: dict | None = None
        self.t0 = time.perf_counter()
        self.drops = DropCounter(lambda m: self.get_logger().warning(m))
        self.s_tr, self.s_prog, self.s_w, self.s_status = (
            load_schema(n) for n in ("transition", "learner_progress", "actor_weights",
                                     "learner_status"))
        self.sources = [self._make_source(ns) for ns in self.p["sources"]]
        keep = self._restore()
        self.episodes, self.evals = run_logs(self.out, keep)
        self.gate = ParamGate(self, {**config_checks(names), "stage": lambda v: None,
                                     **{p.name: p.check for p in LEARNER_PARAMS}},
                              self._validate, self._apply)
        self.pub_status = self.create_publisher(self.s_status.msg_type(), self.s_status.topic,
                                                self.s_status.qos_profile())
        self.inbox: queue.Queue = queue.Queue(maxsize=self.p["inbox_size"])
        self.stopping = threading.Event()
        for i, src in enumerate(self.sources):
            self.create_subscription(self.s_tr.msg_type(), topic(src.ns, self.s_tr.topic),
                                     lambda msg, i=i: self.on_transition(i, msg),
                                     self.s_tr.qos_profile())
        self.status_timer = self.create_timer(self.p["status_period"], self.publish_status)
        self.gate.mirror(self._schedule_params())
        self.publish_weights()
        self.publish_progress()
        self.trainer = threading.Thread(target=self.train_loop, name="train", daemon=True)
        self.trainer.start()
        self.get_logger().info(
            f"learner ready: {tc.env_id}, algo {self.cfg.schedule.algo}, sources "
            f"{[s.ns or '.' for s in self.sources]}, buffer {len(self.agent.buffer)}, "
            f"stage {self.agent.schedule.stage}, H {self.agent.schedule.horizon}")

    def _make_source(self, ns: str) -> Source:
        return Source(ns, EpisodePlan(self.cfg.trainer),
                      self.create_publisher(self.s_prog.msg_type(),
                                            topic(ns, self.s_prog.topic),
                                            self.s_prog.qos_profile()),
                      self.create_publisher(self.s_w.msg_type(), topic(ns, self.s_w.topic),
                                            self.s_w.qos_profile()))

    # -- start-up ------------------------------------------------------------------------
    def _remove_stale_temps(self) -> None:
        """A learner killed while writing leaves save_checkpoint's temp file behind; it is
        never read (only checkpoint.pt is), and removed here so they cannot pile up."""
        for tmp in self.out.glob(f".{self.ckpt_path.name}.*.tmp"):
            self.get_logger().warning(f"removing {tmp} (a checkpoint write that never "
                                      f"finished; {self.ckpt_path.name} is intact)")
            tmp.unlink(missing_ok=True)

    def _restore(self) -> int | None:
        """Resume from the checkpoint (resume: true), else pre-fill from bags if asked."""
        if self.cfg.trainer.resume and self.ckpt_path.exists():
            try:
                self._load(self.ckpt_path)
            except (CheckpointError, KeyError, TypeError, ValueError, RuntimeError,
                    AttributeError, IndexError) as exc:
                why = str(exc) if isinstance(exc, CheckpointError) else (
                    f"{self.ckpt_path}: not a checkpoint of this learner "
                    f"({type(exc).__name__}: {exc})")
                self.get_logger().fatal(f"refusing to start: {why}")
                raise SystemExit(f"learner: refusing to start: {why}. Move the file away or "
                                 "set resume: false.") from None
            self.get_logger().info(f"resumed from {self.ckpt_path}: episode "
                                   f"{self.agent.schedule.episode}, buffer "
                                   f"{len(self.agent.buffer)}, stage "
                                   f"{self.agent.schedule.stage}, H "
                                   f"{self.agent.schedule.horizon}")
            return self.agent.schedule.episode
        if self.p["prefill_bags"]:
            from ..bags.replay import prefill_buffer
            counts = prefill_buffer(self.agent.buffer, list(self.p["prefill_bags"]),
                                    log=self.get_logger().info)
            self.get_logger().info(f"pre-filled from bags: {counts}")
        return None

    def _load(self, path: Path) -> None:
        """Load a checkpoint (tensors and plain containers only, never code) into the agent;
        raises on a torn, foreign or incompatible file."""
        payload = load_checkpoint(path)
        saved = payload["config"]
        for section, name in (("trainer", "env_id"), ("schedule", "algo")):
            mine = getattr(getattr(self.cfg, section), name)
            if saved[section][name] != mine:
                raise CheckpointError(f"{path}: written for {name} {saved[section][name]!r}, "
                                      f"this learner runs {mine!r}")
        lp = payload["learner"]
        self.agent.load_state_dict(payload["agent"])
        self.weights_version = int(lp["weights_version"])
        for src in self.sources:
            saved = lp["sources"].get(src.ns or ".", {})
            src.plan.train_episodes = int(saved.get("train_episodes", 0))
            src.plan.train_steps = int(saved.get("train_steps", 0))
            src.state.ingested = int(saved.get("ingested", 0))
            src.plan.skip_pending_eval()     # the sims decide; we resume mid-run

    # -- parameters ----------------------------------------------------------------------
    def _schedule_params(self) -> dict:
        sch = self.agent.schedule
        return {"stage": sch.stage, "horizon": sch.horizon}

    def _validate(self, changes: dict) -> str | None:
        if "stage" in changes or "horizon" in changes:
            with self.lock:
                return self.agent.schedule.check(changes.get("stage"), changes.get("horizon"))
        return None

    def _apply(self, changes: dict) -> None:
        for name in [n for n in changes if n in self.p]:     # node-only (not read-only) ones
            self.p[name] = changes.pop(name)
            if name == "status_period":
                self.status_timer.timer_period_ns = int(self.p[name] * 1e9)
        known = spec_by_name()
        changes = {k: v for k, v in changes.items() if k in known or k == "stage"}
        with self.lock:
            sched = {k: int(changes.pop(k)) for k in ("stage", "horizon") if k in changes}
            if sched:
                self.agent.schedule.set(**sched)
            for name, value in changes.items():
                self.agent.set_param(name, list(value) if isinstance(value, tuple) else value)
        if sched:
            self.get_logger().info(f"schedule set from outside: {self._schedule_params()}")
            self.gate.mirror(self._schedule_params())

    # -- the hot path --------------------------------------------------------------------
    def on_transition(self, source: int, msg) -> None:
        """Executor thread: validate and hand over; the training thread does the rest."""
        try:
            t = self.s_tr.decode(msg, self.dims)
        except WireError as exc:
            self.drops.drop("transition", exc)
            return
        big = self.p["max_abs_value"]
        if abs(t["reward"]) > big or any(np.abs(t[k]).max() > big
                                         for k in ("obs", "action", "next_obs")):
            self.drops.drop("transition", "range", f"a value beyond +-{big:g} (max_abs_value)")
            return
        try:
            self.inbox.put_nowait((source, t))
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
                self.ingest(self.sources[source], t)
                self.flush_checkpoint()
            except Exception as exc:  # never die silently: report and stop (close() saves)
                self.get_logger().error(f"training failed: {exc!r}")
                self.exit_code = 1
                return

    def ingest(self, src: Source, t: dict) -> None:
        st = src.state
        if check_sequence(st, t["seq"]) == "restart":
            src.restarts += 1
            self.get_logger().warning(f"{src.ns or '.'}: seq went back to {t['seq']}: "
                                      "sim restarted")
            if st.open_episode is not None:      # even if the new sim reuses its index
                self._close_broken_episode(src)
            if st.eval_returns:                  # the new sim runs its evaluation block anew
                self.get_logger().warning(f"{src.ns or '.'}: discarding a partial evaluation "
                                          f"block ({len(st.eval_returns)} episodes)")
                st.eval_returns = []
        elif st.open_episode is not None and \
                (t["episode"], bool(t["eval"])) != (st.open_episode, st.open_eval):
            self._close_broken_episode(src)
        st.open_episode, st.open_eval = t["episode"], bool(t["eval"])
        st.ep_return += t["reward"]
        st.ep_length += 1
        done = bool(t["terminated"] or t["truncated"])
        if t["eval"]:
            if done:
                self._end_eval_episode(src)
            return
        with self.lock:
            a = self.agent
            before = (a.random_phase(), a.schedule.stage, a.updates)
            a.observe(t["obs"], t["action"], t["reward"], t["next_obs"],
                      bool(t["terminated"]), bool(t["truncated"]))
            a.update()
            st.ingested += 1
            if done:
                self._end_train_episode(src)
            changed = before[:2] != (a.random_phase(), a.schedule.stage)
            due = a.updates != before[2] and a.updates % self.p["weights_every"] == 0
        self.flush_checkpoint()
        if changed or due:
            self.publish_weights()
        self.publish_progress(src)

    def _close_broken_episode(self, src: Source) -> None:
        """The stream moved to another episode without ending this one (sim restart/reset):
        its transitions stay in the buffer, the episode is closed as if truncated."""
        st = src.state
        st.broken_episodes += 1
        self.get_logger().warning(f"{src.ns or '.'}: episode {st.open_episode} ended without "
                                  f"a final transition: kept its {st.ep_length} steps")
        if st.open_eval:
            st.ep_return, st.ep_length, st.open_episode = 0.0, 0, None
            return
        with self.lock:
            self._end_train_episode(src)

    def _end_train_episode(self, src: Source) -> None:
        st, sch = src.state, self.agent.schedule
        self.agent.end_episode()
        src.plan.done(Episode(False, src.plan.train_episodes, 0), st.ep_length)
        self.episodes.write({"episode": sch.episode - 1, "env_steps": self.agent.env_steps,
                             "return": st.ep_return, "length": st.ep_length,
                             "stage": sch.stage, "horizon": sch.horizon,
                             "wall_s": round(time.perf_counter() - self.t0, 3),
                             "source": src.ns})
        self.get_logger().info(f"episode {sch.episode} return {st.ep_return:8.1f} stage "
                               f"{sch.stage} H {sch.horizon} steps {self.agent.env_steps}"
                               + (f" ({src.ns})" if len(self.sources) > 1 else ""))
        st.ep_return, st.ep_length, st.open_episode = 0.0, 0, None
        every = self.cfg.trainer.checkpoint_every
        if every and sch.episode % every == 0:
            self.pending_ckpt = self.snapshot()      # written by ingest() once unlocked
        self.gate.mirror(self._schedule_params())
        self._maybe_finish()

    def _end_eval_episode(self, src: Source) -> None:
        st = src.state
        st.eval_returns.append(st.ep_return)
        st.ep_return, st.ep_length, st.open_episode = 0.0, 0, None
        n = self.cfg.trainer.eval_episodes
        if len(st.eval_returns) < n:
            return
        self.eval_return = float(np.mean(st.eval_returns))
        sch = self.agent.schedule
        self.evals.write({"episode": sch.episode, "env_steps": self.agent.env_steps,
                          "eval_return": self.eval_return,
                          "eval_std": float(np.std(st.eval_returns)),
                          "stage": sch.stage, "horizon": sch.horizon, "source": src.ns})
        self.get_logger().info(f"eval after {self.agent.env_steps} steps: "
                               f"{self.eval_return:8.1f}")
        st.eval_returns = []
        for _ in range(n):
            src.plan.done(Episode(True, src.plan.eval_blocks, 0), 0)
        self._maybe_finish()

    def _maybe_finish(self) -> None:
        if self.p["exit_when_done"] and all(s.plan.next() is None for s in self.sources):
            self.get_logger().info(f"run complete: {self.agent.env_steps} training steps")
            self.exit_code = 0

    # -- outputs -------------------------------------------------------------------------
    def publish_weights(self) -> None:
        with self.lock:
            state = {k: v.numpy() for k, v in self.agent.actor_state().items()}
            meta = actor_meta(self.agent)
        self.weights_version += 1
        msg = self.s_w.encode({"version": self.weights_version, "meta": meta, "state": state})
        for src in self.sources:
            src.pub_weights.publish(msg)

    def progress_values(self, src: Source) -> dict:
        """learner_progress for one source. The budget is counted as if the open training
        episode had just ended, which is what happens when its sim restarts; a restarted sim
        resumes its EpisodePlan from these counts."""
        with self.lock:
            st, plan = src.state, src.plan
            episodes, steps = plan.train_episodes, plan.train_steps
            if st.open_episode is not None and not st.open_eval:
                episodes, steps = episodes + 1, steps + st.ep_length
                every = self.cfg.trainer.eval_every
                eval_due = bool(every) and episodes % every == 0
            else:
                nxt = plan.next()
                eval_due = nxt is not None and nxt.eval
            return {"ingested": st.ingested, "episode": self.agent.schedule.episode,
                    "train_episodes": episodes, "train_steps": steps,
                    "eval_due": int(eval_due)}

    def publish_progress(self, only: Source | None = None) -> None:
        # under the lock: the training thread and the heartbeat timer both publish, and a
        # sim must never see the count go back (it would take it for a learner restart)
        with self.lock:
            for src in [only] if only else self.sources:
                src.pub_progress.publish(self.s_prog.encode(self.progress_values(src)))

    def status_values(self) -> dict:
        a, sch = self.agent, self.agent.schedule
        values = {"stage": sch.stage, "stage_name": STAGE_NAMES[sch.stage],
                  "horizon": sch.horizon, "e_rd": self.cfg.schedule.reduce_every,
                  "episode": sch.episode, "buffer_size": len(a.buffer),
                  "env_steps": a.env_steps, "updates": a.updates,
                  "eval_return": self.eval_return, "weights_version": self.weights_version,
                  "lost": sum(s.state.lost for s in self.sources),
                  "broken_episodes": sum(s.state.broken_episodes for s in self.sources),
                  "sim_restarts": sum(s.restarts for s in self.sources),
                  "refused_params": self.gate.refused, "inbox": self.inbox.qsize(),
                  **a.last_losses, **self.drops.as_dict()}
        if len(self.sources) > 1:
            for s in self.sources:
                values[f"ingested{s.ns}"] = s.state.ingested
        return values

    def publish_status(self) -> None:
        self.publish_progress()            # doubles as a heartbeat for sims that join late
        self.pub_status.publish(encode_status(self.status_values(), "gtmbmf_ros/learner",
                                              stamp=self.get_clock().now().to_msg()))

    def snapshot(self) -> dict:
        """The checkpoint payload, copied under the lock (training may go on meanwhile). The
        buffer's state is already a fresh copy (ordered rows); everything else is deep-copied."""
        with self.lock:
            agent = self.agent.state_dict()
            buffer = agent.pop("buffer")
            payload = copy.deepcopy({
                "agent": agent, "config": to_dict(self.cfg),
                "learner": {"weights_version": self.weights_version,
                            "sources": {s.ns or ".": {"train_episodes": s.plan.train_episodes,
                                                      "train_steps": s.plan.train_steps,
                                                      "ingested": s.state.ingested}
                                        for s in self.sources}}})
        payload["agent"]["buffer"] = buffer
        return payload

    def checkpoint(self, payload: dict | None = None) -> None:
        """Write a snapshot; the (fsync'd, possibly slow) write holds no lock, so parameter
        services and the heartbeat answer while it runs."""
        save_checkpoint(self.ckpt_path, payload or self.snapshot())

    def flush_checkpoint(self) -> None:
        if self.pending_ckpt is not None:
            payload, self.pending_ckpt = self.pending_ckpt, None
            self.checkpoint(payload)

    def close(self) -> None:
        """Stop training, then final checkpoint and plot, on every way out."""
        self.stopping.set()
        self.trainer.join(timeout=60)
        if self.cfg.trainer.checkpoint_every:
            self.checkpoint()
        try:
            plot_learning_curve(self.out / "episodes.csv", self.out / "evals.csv",
                                self.out / "curve.png", config=self.cfg)
        except Exception as exc:  # a plot must never lose the checkpoint
            self.get_logger().warning(f"plot failed: {exc}")


def main(args: list[str] | None = None) -> int:
    return run_node(LearnerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
