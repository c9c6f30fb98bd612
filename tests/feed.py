"""Publish synthetic pendulum-shaped transitions, as a sim would (for learner-only tests)."""
from __future__ import annotations

import numpy as np

from gtmbmf_ros.wire import load_schema

DIMS = {"obs_dim": 3, "act_dim": 1}


class Feeder:
    def __init__(self, probe, seed: int = 0) -> None:
        self.probe = probe
        self.schema = load_schema("transition")
        self.pub = probe.publisher("transition")
        self.rng = np.random.default_rng(seed)
        self.seq = 0
        self.episode = 0
        self.sent: list[dict] = []
        probe.listen("learner_progress", {})
        probe.wait_for(lambda: self.pub.get_subscription_count() > 0, 30, "learner subscription")

    def values(self, step: int, last: bool) -> dict:
        th = self.rng.uniform(-np.pi, np.pi)
        obs = np.array([np.cos(th), np.sin(th), self.rng.uniform(-8, 8)])
        return {"seq": self.seq, "episode": self.episode, "step": step, "obs": obs,
                "action": self.rng.uniform(-2, 2, 1), "reward": float(-th * th),
                "next_obs": obs * 0.99, "terminated": 0, "truncated": int(last), "eval": 0}

    def episode_of(self, steps: int = 200) -> None:
        for step in range(steps):
            v = self.values(step, step == steps - 1)
            self.pub.publish(self.schema.encode(v, DIMS))
            self.sent.append(v)
            self.seq += 1
        self.episode += 1
        self.wait_ingested(len(self.sent))

    def ingested(self) -> int:
        msgs = self.probe.messages("learner_progress")
        return msgs[-1]["ingested"] if msgs else -1

    def wait_ingested(self, n: int, timeout: float = 120) -> None:
        self.probe.wait_for(lambda: self.ingested() >= n, timeout, f"learner to ingest {n}")
