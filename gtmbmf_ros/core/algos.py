"""GT-Mb-Mf and its four baselines, each said once: what it does in every stage.

The agent and the schedule ask an :class:`Algorithm` (which critic target, which actor loss,
whether it acts with the planner, when the world model trains, how the schedule moves) and never
test the method's name.  ``config.ALGOS`` stays the one list of names; :data:`ALGORITHMS` holds
a record for each of them.

The stages (Algorithm 1 of the paper):

1. PRETRAIN: model-free DDPG for E_p episodes (or ``pretrain_steps``), random actions first.
2. IMITATION: the actor imitates the MPC planner's best first action at horizon H.
3. FINETUNE: model-free DDPG at H = 0.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .config import ALGOS

PRETRAIN, IMITATION, FINETUNE = 1, 2, 3
STAGES = (PRETRAIN, IMITATION, FINETUNE)


@dataclass(frozen=True)
class Algorithm:
    """One method as data: the stages it walks and what it learns and does in each of them."""

    name: str
    summary: str
    # Stages the schedule walks through, in order. One stage: the schedule never moves.  A
    # method without stage 2 can still be put there from outside (``stage`` parameter); it then
    # imitates the planner, and H moves by ``horizon_decay``.
    stages: tuple[int, ...]
    # How H moves in stage 2: "gradual" drops it by 1 every E_rd episodes (reduce_every, or
    # reduce_every_steps); "switch" holds it for E_mb (imitation_episodes / imitation_steps) and
    # then drops it to 0.  Either way stage 3 begins when H reaches 0.
    horizon_decay: Literal["gradual", "switch"] = "gradual"
    # Stages in which the dynamics/reward (+ termination) models train.
    model_stages: tuple[int, ...] = ()
    # Critic target: "td" is one-step TD r + gamma Q'(s', mu'(s')) (paper eq. 5); "mve" expands
    # it with mve_horizon imagined model steps (model-based value expansion).
    critic_target: Literal["td", "mve"] = "td"
    # Act with the planner instead of mu(s). Such a method keeps mu and Q only for the planner's
    # terminal value: they learn by DPG/TD, never by imitation, and not at all without it.
    acts_with_planner: bool = False

    def __post_init__(self) -> None:
        if not self.stages or not set(self.stages) <= set(STAGES):
            raise ValueError(f"{self.name}: stages must be drawn from {STAGES}")
        if self.horizon_decay not in ("gradual", "switch"):
            raise ValueError(f"{self.name}: unknown horizon_decay {self.horizon_decay!r}")
        if self.critic_target not in ("td", "mve"):
            raise ValueError(f"{self.name}: unknown critic_target {self.critic_target!r}")

    @property
    def fixed_stage(self) -> int | None:
        """The one stage of a method whose schedule never moves (mpc: 2), else None."""
        return self.stages[0] if len(self.stages) == 1 else None

    def after_pretrain(self, horizon: int) -> int:
        """The stage that follows stage 1: imitation if the method has it and H > 0."""
        return IMITATION if IMITATION in self.stages and horizon > 0 else FINETUNE

    def imitates(self, stage: int, horizon: int) -> bool:
        """The actor's loss: imitation of the planner's labels (eq. 6) in stage 2 at H > 0,
        DPG (eq. 7) otherwise.  Stage 2 of a method that acts with the planner is acting, not
        imitation."""
        return not self.acts_with_planner and stage == IMITATION and horizon > 0

    def trains_model(self, stage: int) -> bool:
        return stage in self.model_stages

    def learns_actor_critic(self, terminal_value: bool) -> bool:
        """mu and Q learn unless the planner acts and scores without them (Mb-Mf's MPC)."""
        return not self.acts_with_planner or terminal_value


ALGORITHMS: dict[str, Algorithm] = {a.name: a for a in (
    Algorithm("gtmbmf", "GT-Mb-Mf: DDPG pre-training, imitation of MPC at a horizon that drops "
              "by 1 every E_rd episodes, then DDPG at H = 0",
              stages=STAGES, horizon_decay="gradual", model_stages=(PRETRAIN, IMITATION)),
    Algorithm("ddpg", "DDPG: model-free throughout (stage 1, then stage 3 at H = 0); the world "
              "model never trains",
              stages=(PRETRAIN, FINETUNE)),
    Algorithm("mbmf", "Mb-Mf: like GT-Mb-Mf, but H stays fixed for E_mb episodes and then "
              "switches to 0 at once",
              stages=STAGES, horizon_decay="switch", model_stages=(PRETRAIN, IMITATION)),
    Algorithm("mpc", "Pure MPC: acts with the planner at a fixed H for ever (stage 2, no "
              "random phase); mu and Q learn only to serve the terminal value",
              stages=(IMITATION,), model_stages=STAGES, acts_with_planner=True),
    Algorithm("mve", "MVE: DDPG whose critic target expands mve_horizon imagined model steps; "
              "the world model trains throughout",
              stages=(PRETRAIN, FINETUNE), model_stages=STAGES, critic_target="mve"),
)}

if tuple(ALGORITHMS) != ALGOS:   # config.ALGOS is the one list of names; keep them in step
    raise ImportError(f"core.algos defines {tuple(ALGORITHMS)}, config.ALGOS is {ALGOS}")


def learner_problem(cfg) -> str | None:
    """Why the config's learner cannot run its algo, or None. MVE's target expands imagined
    steps along a deterministic mu' with Q'(s, mu'(s)) at the end; a soft expansion is not
    built, so learner sac with algo mve is refused rather than silently mixed."""
    if cfg.learn.learner == "sac" and cfg.schedule.algo == "mve":
        return "learner: sac does not run with algo mve (its target expands a deterministic " \
               "mu'); use learner ddpg or another algo"
    return None


def algorithm(name: str) -> Algorithm:
    """The record for a config ``algo`` name."""
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"unknown algo {name!r} (known: {', '.join(ALGOS)})") from None
