"""``sim`` node: a gymnasium/MuJoCo environment on the ROS graph.

Publishes observation, reward, joint_states, transition, episode (and /clock); takes commands;
offers ``sim/reset``.  Lockstep mode advances only when the command for the current
observation arrived, and waits while the learner is more than ``max_lag`` transitions behind,
so the loop does what the in-process trainer does.  Real-time mode steps at ``control_rate``
holding the last command, like a real robot; with ``wait_for_learner`` (the default) it takes
its first step only once every learner it feeds (each node publishing this source's
``learner_progress``) subscribes to ``transition`` and has reported, holds while no learner
listens, and follows the learner's count when it comes back short (restarted), so every
training transition the learner counts reached it and the run ends on the learner's budget.
The episode protocol (train/eval, seeds, end) is core's EpisodePlan, the same object the
trainer follows.
"""
from __future__ import annotations

import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ..core.config import Config
from ..core.episodes import EVAL_SEED_OFFSET, Episode, EpisodePlan
from ..core.node_params import SIM_CONFIG, SIM_PARAMS
from ..envs import make_env
from ..envs.factory import joint_state, step_seconds
from ..wire import DropCounter, WireError, load_schema, node_status
from .params import declare_config, declare_node_params
from .runtime import run_node

class SimNode(Node):
    def __init__(self, cfg: Config | None = None) -> None:
        super().__init__("sim")
        self.cfg = cfg or Config()
        declare_config(self, self.cfg, SIM_CONFIG)
        self.params = declare_node_params(self, SIM_PARAMS)
        tc = self.cfg.trainer
        self.envs = {False: make_env(tc.env_id, seed=tc.seed),
                     True: make_env(tc.env_id, seed=tc.seed + EVAL_SEED_OFFSET)}
        env = self.envs[False]
        self.dims = {"obs_dim": env.observation_space.shape[0],
                     "act_dim": env.action_space.shape[0]}
        self.low, self.high = env.action_space.low, env.action_space.high
        self.dt = step_seconds(env)
        self.episode_plan = EpisodePlan(tc)
        self.drops = DropCounter(lambda m: self.get_logger().warning(m))
        self.schemas = {n: load_schema(n) for n in
                        ("observation", "command", "reward", "transition", "episode",
                         "learner_progress", "joint_states", "clock")}
        pub = {n: self.create_publisher(self.schemas[n].msg_type(), self.schemas[n].topic,
                                        self.schemas[n].qos_profile())
               for n in ("observation", "reward", "transition", "episode", "joint_states")}
        self.pub = pub
        self.clock_pub = (self.create_publisher(self.schemas["clock"].msg_type(), "/clock",
                                                self.schemas["clock"].qos_profile())
                          if self.params["publish_clock"] else None)
        s = self.schemas["command"]
        self.create_subscription(s.msg_type(), s.topic, self.on_command, s.qos_profile())
        s = self.schemas["learner_progress"]
        self.progress_sub = self.create_subscription(s.msg_type(), s.topic, self.on_progress,
                                                     s.qos_profile())
        from std_srvs.srv import Trigger
        self.create_service(Trigger, "sim/reset", self.on_reset)
        s = load_schema("sim_status")
        self.pub_status = self.create_publisher(s.msg_type(), s.topic, s.qos_profile())
        # the sim is the clock: its own timers run on steady time, or with use_sim_time they
        # would wait for sim time that only they can advance
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self.publish_status, clock=steady)
        self.seq = 0                 # observations published (train and eval)
        self.sim_steps = 0           # env steps taken (drives /clock)
        self.sent_train = 0          # training transitions published
        self.ingested = 0            # learner_progress
        self.stale_commands = 0
        self.physics_errors = 0
        self.pending = False
        self.learner_seen = False
        self._recorder_seen = False
        self.last_progress = time.monotonic()
        self.last_prog: dict | None = None    # the newest learner_progress
        self.progress_at = 0.0       # when it came (monotonic)
        # real time: the learners this sim feeds are subscribed and have reported
        self.learner_ok = False
        self.learner_holds = 0       # times the robot was held: no learner listened
        self.lost_at = 0.0           # when the learner was found gone (monotonic)
        self.next_watch = 0.0
        self.wait_logged = 0.0
        self.resyncs = 0
        self.resends = 0             # observations re-published (no command came in time)
        self.learner_restarts = 0    # times the learner's count went back
        self.resumed = (0, 0)        # (train episodes, steps) adopted from the learner
        self.last_offer = 0.0
        self.latest_action = np.zeros(self.dims["act_dim"])
        self.exit_code = None
        self.episode: Episode | None = None
        self.awaiting: int | None = None
        self.start_episode()
        if self.params["lockstep"]:
            self.create_timer(self.params["resend_after"] / 2, self.resend, clock=steady)
        else:
            self.create_timer(1.0 / self.params["control_rate"], self.realtime_tick, clock=steady)
        self.get_logger().info(f"sim ready: {tc.env_id}, lockstep={self.params['lockstep']}, "
                               f"{tc.total_steps} training steps")

    # -- episodes ------------------------------------------------------------------------
    def start_episode(self) -> None:
        self.episode = self.episode_plan.next()
        if self.episode is None:
            self.get_logger().info(f"run complete: {self.episode_plan.train_steps} training steps")
            self.awaiting = None
            return
        env = self.envs[self.episode.eval]
        self.obs, _ = env.reset(seed=self.episode.seed)
        self.step_in_ep, self.ep_return = 0, 0.0
        self.offer()

    def lagging(self) -> bool:
        """Held back: the recorder (wait_for_recorder) or the learner is not there yet; in
        lockstep also while the learner is more than max_lag behind."""
        if not self.recorder_ready():
            return True
        if not self.params["wait_for_learner"]:
            return False
        if not self.params["lockstep"]:
            return not self.learner_ok
        return not self.learner_seen or (not self.episode.eval and
                                         self.sent_train - self.ingested > self.params["max_lag"])

    def offer(self) -> None:
        """Publish the current observation unless the learner is too far behind."""
        if self.episode is None:
            return
        if self.lagging():
            self.pending = True
            return
        self.pending = False
        self.awaiting = self.seq
        self.last_offer = time.monotonic()
        self.pub["observation"].publish(self.schemas["observation"].encode(
            {"seq": self.seq, "episode": self.episode.index, "step": self.step_in_ep,
             "obs": self.obs, "eval": int(self.episode.eval)}, self.dims))

    def recorder_ready(self) -> bool:
        if not self.params["wait_for_recorder"] or self._recorder_seen:
            return True
        self._recorder_seen = all(
            any(i.node_name == "recorder" for i in self.get_subscriptions_info_by_topic(
                pub.topic_name)) for pub in self.pub.values())
        if self._recorder_seen:
            self.get_logger().info("recorder subscribed: starting")
        return self._recorder_seen

    # -- real time: the learner is there before the robot moves ---------------------------
    def learner_missing(self, matched: bool = True) -> str | None:
        """Why the learners this sim feeds cannot take its transitions yet, or None.

        A learner is a node publishing this source's learner_progress. Each must subscribe
        to ``transition`` (graph), and with ``matched`` the transition publisher must be
        matched to at least as many readers as there are learners and recorders among its
        subscribers (a volatile reliable topic delivers only what is published after the
        match). The graph does not tell a learner from a tool that only echoes the topic,
        so a reader that is neither does not count."""
        def names(infos) -> set[str]:
            return {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos}
        learners = names(self.get_publishers_info_by_topic(self.progress_sub.topic_name))
        if not learners:
            return "no node publishes learner_progress"
        readers = names(self.get_subscriptions_info_by_topic(
            self.pub["transition"].topic_name))
        if learners - readers:
            return f"{', '.join(sorted(learners - readers))} not subscribed to transition"
        if not matched:
            return None
        need = len(learners | {r for r in readers if r.rsplit("/", 1)[1] == "recorder"})
        if self.pub["transition"].get_subscription_count() < need:
            return "transition not matched to the learner yet"
        if self.progress_at <= self.lost_at:
            return "no learner_progress yet" if not self.lost_at else \
                "no learner_progress from the learner since it was gone"
        return None

    def watch_learner(self) -> None:
        """Real time, every tick: start (or go on) once the learner is there; hold the robot
        while it is gone. Graph queries at most every 0.1 s while waiting, 1 s while
        running."""
        now = time.monotonic()
        if now < self.next_watch:
            return
        self.next_watch = now + (1.0 if self.learner_ok else 0.1)
        why = self.learner_missing(matched=not self.learner_ok)
        if self.learner_ok:
            if why is not None:
                self.learner_ok, self.pending, self.lost_at = False, True, now
                self.learner_holds += 1
                self.wait_logged = now
                self.get_logger().warning(
                    f"learner gone ({why}) after {self.sent_train} training transitions: "
                    "holding the robot until a learner is back (wait_for_learner)")
            return
        if why is not None:
            if now - self.wait_logged >= 10.0 or not self.wait_logged:
                self.wait_logged = now
                self.get_logger().info(
                    f"waiting for the learner before the {'next' if self.sim_steps else 'first'}"
                    f" step ({why}); wait_for_learner:=false runs without one")
            return
        self.learner_ok = True
        if self.sim_steps and self.last_prog is not None and \
                self.last_prog["ingested"] != self.sent_train:
            # it came back with fewer: what was sent while it was gone is lost to it
            self.learner_restarts += 1
            self.adopt(self.last_prog, f"the learner came back with {self.ingested} of "
                       f"{self.sent_train} training transitions")
            return
        self.get_logger().info(
            f"learner subscribed: {'going on' if self.sim_steps else 'starting'}")
        if self.pending:
            self.offer()

    def watch_end(self) -> None:
        """Real time, run complete here: a learner that stopped short of what was sent (it
        lost transitions: a restart, a drop) would wait forever for the budget. Once its
        count has not moved for resync_after s while its heartbeat still comes (it is alive,
        not gone: a gone one is followed when it comes back), follow it and run the missing
        steps."""
        now = time.monotonic()
        if not (self.params["wait_for_learner"] and self.last_prog is not None) or \
                self.ingested >= self.sent_train or \
                now - self.last_progress <= self.params["resync_after"] or \
                now - self.progress_at > self.params["resync_after"]:
            return
        self.resyncs += 1
        self.get_logger().warning(
            f"run complete here, but the learner has {self.ingested} of {self.sent_train} "
            f"training transitions and has not moved for {self.params['resync_after']} s: "
            "following its count")
        self.adopt(self.last_prog, "transitions lost")

    def resend(self) -> None:
        now = time.monotonic()
        if self.episode is None:
            return
        if self.pending and not self._recorder_seen and self.recorder_ready():
            self.offer()
            return
        if self.pending and self.learner_seen and \
                now - self.last_progress > self.params["resync_after"]:
            self.resyncs += 1
            self.get_logger().warning(
                f"learner stuck at {self.ingested} of {self.sent_train} transitions for "
                f"{self.params['resync_after']} s (restarted?): resynchronising")
            self.sent_train = self.ingested
            self.last_progress = now
            self.offer()
        elif not self.pending and self.awaiting is not None and \
                now - self.last_offer > self.params["resend_after"]:
            self.resends += 1
            self.offer()

    # -- inputs --------------------------------------------------------------------------
    def on_progress(self, msg) -> None:
        try:
            prog = self.schemas["learner_progress"].decode(msg)
        except WireError as exc:
            self.drops.drop("learner_progress", exc)
            return
        ingested = prog["ingested"]
        if not self.learner_seen and self.sim_steps == 0 and \
                (prog["train_episodes"] or prog["train_steps"] or ingested):
            self.adopt(prog)
        elif self.learner_seen and ingested < self.ingested:
            self.learner_went_back(prog)
        elif self.learner_seen and self.budget_done_there(prog):
            self.follow_finished(prog)
        if ingested != self.ingested or not self.learner_seen:
            self.last_progress = time.monotonic()
        self.ingested, self.learner_seen = ingested, True
        self.last_prog, self.progress_at = prog, time.monotonic()
        if self.pending and not self.lagging():
            self.offer()

    def adopt(self, prog: dict, why: str = "") -> None:
        """Continue the learner's count for this source (training budget, evaluation blocks)
        and start the next episode from it: at first contact with a learner that has already
        trained on this source (this sim was restarted, and has not stepped yet), or when the
        learner itself restarted."""
        self.episode_plan.resume(prog["train_episodes"], prog["train_steps"],
                                 bool(prog["eval_due"]))
        self.sent_train = prog["ingested"]      # back-pressure baseline: the learner's count
        self.resumed = (prog["train_episodes"], prog["train_steps"])
        self.get_logger().info(
            f"learner has {prog['train_episodes']} training episodes ({prog['train_steps']} "
            f"steps) from this source: resuming the run there"
            + (" with an evaluation block" if prog["eval_due"] else "")
            + (f" ({why})" if why else ""))
        self.start_episode()

    def learner_went_back(self, prog: dict) -> None:
        """The learner counts fewer transitions than it did: it was restarted (from its last
        checkpoint, or from scratch) and lost what came since. Follow its count, so the run
        still ends on its budget, and start the episode in progress again (the learner has
        not seen its beginning)."""
        self.learner_restarts += 1
        if not self.params["lockstep"]:
            self.learner_ok = False   # its transition reader may not be matched yet
        self.get_logger().warning(
            f"learner went back from {self.ingested} to {prog['ingested']} training "
            "transitions (restarted): following its count, episode restarted")
        self.abandon_episode()
        self.adopt(prog, "the learner restarted")

    def budget_done_there(self, prog: dict) -> bool:
        """The learner has booked the whole budget while this training episode still counts
        towards it here: the learner's count ran ahead of this sim's (it kept an episode
        this sim had given up after a restart), and it takes no more training rows."""
        ep, total = self.episode, self.cfg.trainer.total_steps
        return ep is not None and not ep.eval and prog["train_steps"] >= total > \
            self.episode_plan.train_steps + self.step_in_ep

    def follow_finished(self, prog: dict) -> None:
        self.get_logger().warning(
            f"the learner has booked all {prog['train_steps']} training steps, this sim "
            f"counted {self.episode_plan.train_steps + self.step_in_ep}: following its count")
        self.abandon_episode()
        self.adopt(prog, "its budget is done")

    def abandon_episode(self) -> None:
        """The episode in progress ends here without a final transition (cut)."""
        ep = self.episode
        if ep is not None:
            self.pub["episode"].publish(self.schemas["episode"].encode(
                {"episode": ep.index, "return": self.ep_return, "length": self.step_in_ep,
                 "eval": int(ep.eval), "terminated": 0, "truncated": 1}))

    def on_command(self, msg) -> None:
        try:
            cmd = self.schemas["command"].decode(msg, self.dims,
                                                 allow_plain=not self.params["lockstep"])
        except WireError as exc:
            self.drops.drop("command", exc)
            return
        if not self.params["lockstep"]:
            self.latest_action = cmd["action"]
            return
        if self.episode is None or cmd.get("seq") != self.awaiting:
            self.stale_commands += 1      # a resend's duplicate answer, or a late one
            return
        self.awaiting = None
        self.step(cmd["action"])

    def realtime_tick(self) -> None:
        if self.episode is None:
            self.watch_end()
            return
        if self.params["wait_for_learner"]:
            self.watch_learner()
        if self.pending:      # held back: the robot starts once recorder and learner listen
            self.offer()
            return
        self.step(self.latest_action)

    def on_reset(self, request, response):
        if self.episode is None:
            response.success, response.message = False, "run complete"
            return response
        self.finish_episode(terminated=False, truncated=True)
        response.success, response.message = True, "episode truncated; next episode started"
        return response

    # -- stepping ------------------------------------------------------------------------
    def step(self, action: np.ndarray) -> None:
        ep = self.episode
        env = self.envs[ep.eval]
        action = np.clip(np.asarray(action, np.float64), self.low, self.high)
        next_obs, reward, term, trunc, info = env.step(action.astype(np.float32))
        if "physics_error" in info:
            self.physics_errors += 1
            self.get_logger().warning(f"physics error, episode ended: {info['physics_error']}")
        self.sim_steps += 1
        self.step_in_ep += 1
        self.ep_return += float(reward)
        if not ep.eval:
            self.sent_train += 1
            if self.episode_plan.train_steps + self.step_in_ep >= self.cfg.trainer.total_steps:
                trunc = True            # the run's budget ends this episode
        stamp = self.publish_clock()
        self.pub["transition"].publish(self.schemas["transition"].encode(
            {"seq": self.seq, "episode": ep.index, "step": self.step_in_ep - 1, "obs": self.obs,
             "action": action, "reward": float(reward), "next_obs": next_obs,
             "terminated": int(bool(term)), "truncated": int(bool(trunc)),
             "eval": int(ep.eval)}, self.dims))
        self.pub["reward"].publish(self.schemas["reward"].encode({"data": float(reward)}))
        self.publish_joints(env, stamp)
        self.seq += 1
        self.obs = next_obs
        if term or trunc:
            self.finish_episode(bool(term), bool(trunc))
        else:
            self.offer()

    def finish_episode(self, terminated: bool, truncated: bool) -> None:
        ep = self.episode
        self.pub["episode"].publish(self.schemas["episode"].encode(
            {"episode": ep.index, "return": self.ep_return, "length": self.step_in_ep,
             "eval": int(ep.eval), "terminated": int(terminated), "truncated": int(truncated)}))
        self.episode_plan.done(ep, self.step_in_ep)
        self.start_episode()

    def publish_status(self) -> None:
        values = {"seq": self.seq, "sim_steps": self.sim_steps, "sent_train": self.sent_train,
                  "ingested": self.ingested, "stale_commands": self.stale_commands,
                  "physics_errors": self.physics_errors, "resyncs": self.resyncs,
                  "resends": self.resends, "learner_restarts": self.learner_restarts,
                  "resumed_train_episodes": self.resumed[0],
                  "resumed_train_steps": self.resumed[1],
                  "learner_holds": self.learner_holds,
                  "waiting": int(self.pending), **self.drops.as_dict()}
        self.pub_status.publish(node_status(self, values))

    def publish_clock(self):
        from builtin_interfaces.msg import Time
        ns = int(round(self.sim_steps * self.dt * 1e9))
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        if self.clock_pub is not None:
            self.clock_pub.publish(self.schemas["clock"].msg_type()(clock=stamp))
        return stamp

    def publish_joints(self, env, stamp) -> None:
        names, pos, vel = joint_state(env)
        msg = self.schemas["joint_states"].msg_type()()
        msg.header.stamp = stamp
        msg.name, msg.position, msg.velocity = names, pos.tolist(), vel.tolist()
        self.pub["joint_states"].publish(msg)


def main(args: list[str] | None = None) -> int:
    return run_node(SimNode, args, name="sim")


if __name__ == "__main__":
    raise SystemExit(main())
