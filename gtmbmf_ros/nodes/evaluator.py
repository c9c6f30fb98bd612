"""``evaluator`` node: evaluates the learner's actor off the robot, on a simulated copy.

Subscribes to ``actor_weights`` (what the policy acts with), ``transition`` (to count the
robot's training transitions: each snapshot is stamped with how much robot time it took),
``learner_progress`` and ``learner_status`` (the learner's counts, for the same stamps).
Snapshots chosen by ``eval_period_s`` / ``eval_every_versions`` / ``eval_every_steps`` are
evaluated in a worker thread with ``eval_episodes`` deterministic episodes (the trainer's
reset seeds), so the executor keeps counting and answering while an evaluation runs. Each
result is a line in the log, a row of ``<out_dir>/evals_offline.csv`` and an ``evaluation``
message; ``evaluator_status`` says how far it is. The logic is ``core.evaluator``.
"""
from __future__ import annotations

import threading

from rclpy.node import Node

from ..core.config import Config
from ..core.evaluator import EvaluationRun, OfflineEvaluator, SnapshotTrigger
from ..core.run_dir import SessionError
from ..wire import DropCounter, WireError, load_schema, node_status
from ..core.node_params import EVALUATOR_CONFIG, EVALUATOR_PARAMS
from ..core.spec import ConfigError
from .params import declare_config, declare_node_params
from .runtime import run_node

class EvaluatorNode(Node):
    def __init__(self) -> None:
        super().__init__("evaluator")
        self.cfg = Config()
        declare_config(self, self.cfg, EVALUATOR_CONFIG)
        self.params = p = declare_node_params(self, EVALUATOR_PARAMS)
        tc = self.cfg.trainer
        import torch
        torch.set_num_threads(tc.threads)
        try:
            trigger = SnapshotTrigger(p["eval_period_s"], p["eval_every_versions"],
                                      p["eval_every_steps"])
        except ValueError as exc:
            raise ConfigError(str(exc)) from None   # one line, exit 2 (run_node)
        self.evaluator = OfflineEvaluator(tc.env_id, tc.seed, tc.eval_episodes)
        env = self.evaluator.env
        self.dims = {"obs_dim": env.observation_space.shape[0],
                     "act_dim": env.action_space.shape[0]}
        try:
            self.run = EvaluationRun(self.evaluator, trigger, tc.out_dir, p["queue_size"],
                                     resume=tc.resume, overwrite=tc.overwrite)
        except SessionError as exc:
            self.evaluator.close()
            self.get_logger().fatal(f"refusing to start: {exc}")
            raise SystemExit(f"evaluator: refusing to start: {exc}") from None
        self.drops = DropCounter(lambda m: self.get_logger().warning(m))
        self.schemas = {n: load_schema(n) for n in (
            "actor_weights", "transition", "learner_progress", "learner_status", "evaluation",
            "evaluator_status")}
        for name, cb in (("actor_weights", self.on_weights),
                         ("transition", self.on_transition),
                         ("learner_progress", self.on_progress),
                         ("learner_status", self.on_learner_status)):
            s = self.schemas[name]
            self.create_subscription(s.msg_type(), s.topic, cb, s.qos_profile())
        s = self.schemas["evaluation"]
        self.pub_eval = self.create_publisher(s.msg_type(), s.topic, s.qos_profile())
        s = self.schemas["evaluator_status"]
        self.pub_status = self.create_publisher(s.msg_type(), s.topic, s.qos_profile())
        self.create_timer(1.0, self.publish_status)
        self.exit_code = None
        self.stopping = threading.Event()
        self.wake = threading.Event()
        self.worker = threading.Thread(target=self.work, name="evaluate", daemon=True)
        self.worker.start()
        self.get_logger().info(
            f"evaluator ready: {tc.env_id}, {tc.eval_episodes} episodes per evaluation, "
            f"every {p['eval_period_s']:g} s / {p['eval_every_versions']} versions"
            f" / {p['eval_every_steps']} robot steps (0: off), queue "
            f"{p['queue_size']}, writing {self.run.log.path if self.run.log else '-'}")

    # -- inputs (executor thread: decode, stamp, hand over) -------------------------------
    def on_weights(self, msg) -> None:
        try:
            w = self.schemas["actor_weights"].decode(msg)
            for key in ("obs_dim", "act_dim", "hidden", "act_low", "act_high"):
                if key not in w["meta"]:
                    raise WireError("layout", f"missing meta {key!r}")
        except WireError as exc:
            self.drops.drop("actor_weights", exc)
            return
        if self.run.weights(w["version"], w["meta"], w["state"]):
            self.wake.set()

    def on_transition(self, msg) -> None:
        try:
            t = self.schemas["transition"].decode(msg, self.dims)
        except WireError as exc:
            self.drops.drop("transition", exc)
            return
        if not t["eval"]:
            self.run.robot_step()

    def on_progress(self, msg) -> None:
        try:
            p = self.schemas["learner_progress"].decode(msg)
        except WireError as exc:
            self.drops.drop("learner_progress", exc)
            return
        self.run.learner_counts(env_steps=p["ingested"], episode=p["train_episodes"])

    def on_learner_status(self, msg) -> None:
        from ..wire import decode_status
        from ..wire.status import as_number

        values = decode_status(msg)
        counts = {k: as_number(values[k]) for k in ("stage", "horizon") if k in values}
        self.run.learner_counts(**{k: v for k, v in counts.items() if isinstance(v, int)})

    # -- evaluation (worker thread) --------------------------------------------------------
    def work(self) -> None:
        while not self.stopping.is_set():
            self.wake.wait(0.2)
            self.wake.clear()
            self.run.poll()
            while not self.stopping.is_set():
                try:
                    result = self.run.evaluate_next()
                except ValueError as exc:
                    self.drops.drop("actor_weights", WireError("shape", str(exc)))
                    continue
                except Exception as exc:  # never die silently: report and stop
                    self.get_logger().error(f"evaluation failed: {exc!r}")
                    self.exit_code = 1
                    return
                if result is None:
                    break
                self.publish_result(result)

    def publish_result(self, r) -> None:
        s = r.snapshot
        self.pub_eval.publish(self.schemas["evaluation"].encode(
            {"eval": r.index, "weights_version": s.version, "robot_steps": s.robot_steps,
             "env_steps": s.env_steps, "episode": s.episode, "eval_return": r.mean,
             "eval_std": r.std, "episodes": len(r.returns)}))
        self.get_logger().info(
            f"eval {r.index}: weights v{s.version} (robot {s.robot_steps} steps, learner "
            f"{s.env_steps}, stage {s.stage}): {r.mean:8.1f} +- {r.std:.1f} over "
            f"{len(r.returns)} episodes in {r.eval_s:.2f} s, {self.run.pending()} waiting")

    def publish_status(self) -> None:
        values = {**self.run.status(), **self.drops.as_dict()}
        self.pub_status.publish(node_status(self, values))

    def close(self) -> None:
        self.stopping.set()
        self.wake.set()
        self.worker.join(timeout=30)
        self.evaluator.close()


def main(args: list[str] | None = None) -> int:
    return run_node(EvaluatorNode, args, name="evaluator")


if __name__ == "__main__":
    raise SystemExit(main())
