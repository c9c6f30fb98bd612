"""``policy`` node: observations in, commands out, from the latest actor the learner sent."""
from __future__ import annotations

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ..core.config import Config
from ..core.node_params import POLICY_CONFIG, POLICY_PARAMS
from ..core.policy import RemotePolicy
from ..envs import make_env
from ..wire import DropCounter, WireError, load_schema, node_status
from .params import ParamGate, declare_config, declare_node_params
from .runtime import run_node

class PolicyNode(Node):
    def __init__(self) -> None:
        super().__init__("policy")
        self.cfg = Config()
        declare_config(self, self.cfg, POLICY_CONFIG)
        self.params = declare_node_params(self, POLICY_PARAMS)
        env = make_env(self.cfg.trainer.env_id)   # only for the spaces
        self.dims = {"obs_dim": env.observation_space.shape[0],
                     "act_dim": env.action_space.shape[0]}
        self.policy = RemotePolicy(env.action_space.low, env.action_space.high,
                                   self.params["policy_seed"])
        env.close()
        self.drops = DropCounter(lambda m: self.get_logger().warning(m))
        self.schemas = {n: load_schema(n) for n in ("observation", "command", "actor_weights")}
        s = self.schemas["command"]
        self.pub = self.create_publisher(s.msg_type(), s.topic, s.qos_profile())
        for name, cb in (("observation", self.on_obs), ("actor_weights", self.on_weights)):
            s = self.schemas[name]
            self.create_subscription(s.msg_type(), s.topic, cb, s.qos_profile())
        self.gate = ParamGate(self, {p.name: p.check for p in POLICY_PARAMS},
                              lambda changes: None, self.params.update)
        s = load_schema("policy_status")
        self.pub_status = self.create_publisher(s.msg_type(), s.topic, s.qos_profile())
        # a heartbeat on steady time: it goes on while sim time stands still
        self.create_timer(1.0, self.publish_status,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.actions = 0
        self.unweighted = 0        # observations answered before any weights arrived
        self.held = 0              # observations left unanswered while waiting for weights
        self.exit_code = None

    def publish_status(self) -> None:
        values = {"weights_version": self.policy.version, "actions": self.actions,
                  "random_phase": int(self.policy.actor is None or
                                      bool(self.policy.meta.get("random_phase", 0))),
                  "waiting_for_weights": int(self.policy.actor is None),
                  "held_no_weights": self.held, "actions_without_weights": self.unweighted,
                  **self.drops.as_dict()}
        self.pub_status.publish(node_status(self, values))

    def on_obs(self, msg) -> None:
        try:
            o = self.schemas["observation"].decode(msg, self.dims)
        except WireError as exc:
            self.drops.drop("observation", exc)
            return
        if self.policy.actor is None:
            if self.params["wait_for_weights"]:
                self.held += 1
                return
            self.unweighted += 1
        action = self.policy.act(o["obs"], explore=self.params["explore"] and not o["eval"])
        if not np.isfinite(action).all():   # an absurd (finite) observation overflowed
            self.drops.drop("observation", "nonfinite_action", "the actor's output is not "
                            "finite for this observation")
            return
        self.pub.publish(self.schemas["command"].encode({"seq": o["seq"], "action": action},
                                                        self.dims))
        self.actions += 1

    def on_weights(self, msg) -> None:
        try:
            w = self.schemas["actor_weights"].decode(msg)
            self.policy.load(w["version"], w["meta"], w["state"])
        except (WireError, ValueError, RuntimeError, KeyError) as exc:
            self.drops.drop("actor_weights", exc if isinstance(exc, WireError)
                            else WireError("shape", str(exc)))


def main(args: list[str] | None = None) -> int:
    return run_node(PolicyNode, args, name="policy")


if __name__ == "__main__":
    raise SystemExit(main())
