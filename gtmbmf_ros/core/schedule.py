"""The GT-Mb-Mf stage/horizon schedule as a small pure object.

Stage 1: model-free pre-training (E_p episodes); stage 2: model-based imitation at horizon H,
which drops by 1 every E_rd episodes; stage 3: model-free fine-tuning (H = 0).  E_p, E_rd and
E_mb can instead be counted in env steps (``pretrain_steps`` etc.): on tasks that terminate
early, the first episodes last a few steps, and an episode count would end imitation before the
world model has seen any data; ``schedule_clock: updates`` counts them in transitions the
learner has trained on, for decoupled learners that fall behind a real-time robot.
Transitions still happen at episode ends, as in the paper.
Its state can be read, set from outside (ROS parameters) and saved; a change takes effect at
the next update because the agent reads the schedule on every update.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

from .algos import FINETUNE, IMITATION, PRETRAIN, algorithm
from .config import ScheduleConfig

STAGE_NAMES = {PRETRAIN: "pretrain", IMITATION: "imitation", FINETUNE: "finetune"}


@dataclass
class ScheduleState:
    episode: int = 0          # finished training episodes
    stage: int = PRETRAIN
    horizon: int = 0          # current planning horizon H
    since_change: int = 0     # stage-2 episodes since H last changed
    env_steps: int = 0        # the schedule clock at the last episode end: env steps, or
                              # (schedule_clock: updates) transitions trained on
    change_step: int = 0      # that clock when H (or the stage) last changed


class Schedule:
    """Walks stages and horizon episode by episode, as the configured algorithm says."""

    def __init__(self, cfg: ScheduleConfig, max_horizon: int = 50) -> None:
        self.cfg = cfg
        self.algorithm = algorithm(cfg.algo)
        self.max_horizon = max_horizon
        self.state = ScheduleState(stage=self.algorithm.stages[0], horizon=cfg.horizon)
        if self.stage == PRETRAIN and cfg.pretrain_episodes == 0 and cfg.pretrain_steps == 0:
            self._enter_imitation()

    # -- reading -------------------------------------------------------------------------
    @property
    def stage(self) -> int:
        return self.state.stage

    @property
    def horizon(self) -> int:
        return self.state.horizon

    @property
    def episode(self) -> int:
        return self.state.episode

    @property
    def imitating(self) -> bool:
        """The actor imitates the planner now (stage 2 with H > 0, per the algorithm)."""
        return self.algorithm.imitates(self.stage, self.horizon)

    # -- advancing -----------------------------------------------------------------------
    def _enter_imitation(self) -> None:
        """Leave stage 1: to stage 2 at the current H, or straight to stage 3 at H = 0."""
        self.state.since_change = 0
        self.state.change_step = self.state.env_steps
        self.state.stage = self.algorithm.after_pretrain(self.state.horizon)
        if self.state.stage == FINETUNE:
            self.state.horizon = 0

    def end_episode(self, env_steps: int | None = None) -> None:
        """Count one finished training episode and apply Algorithm 1's transitions.

        ``env_steps`` is the agent's total so far; the step-counted knobs need it (without it
        the count stays where it was, so only the episode-counted knobs can fire)."""
        st, cfg = self.state, self.cfg
        st.episode += 1
        if env_steps is not None:
            st.env_steps = int(env_steps)
        if self.algorithm.fixed_stage is not None:
            return
        if st.stage == PRETRAIN:
            done = (st.env_steps >= cfg.pretrain_steps if cfg.pretrain_steps
                    else st.episode >= cfg.pretrain_episodes)
            if done:
                self._enter_imitation()
            return
        if st.stage == IMITATION:
            st.since_change += 1
            switch = self.algorithm.horizon_decay == "switch"
            steps = cfg.imitation_steps if switch else cfg.reduce_every_steps
            if steps:
                due = st.env_steps - st.change_step >= steps
            else:
                due = st.since_change >= (cfg.imitation_episodes if switch else cfg.reduce_every)
            if due:
                st.since_change = 0
                st.change_step = st.env_steps
                st.horizon = 0 if switch else st.horizon - 1
                if st.horizon < cfg.min_horizon:
                    st.horizon = 0
                if st.horizon == 0:
                    st.stage = FINETUNE

    # -- setting from outside ------------------------------------------------------------
    def _resolve(self, stage: int | None, horizon: int | None) -> tuple[int, int]:
        """The (stage, horizon) a change means; horizon 0 alone in stage 2 ends imitation."""
        if stage is None and horizon == 0 and self.stage == IMITATION \
                and self.algorithm.fixed_stage is None:
            stage = FINETUNE
        return (self.stage if stage is None else stage,
                self.horizon if horizon is None else horizon)

    def check(self, stage: int | None = None, horizon: int | None = None) -> str | None:
        """Why the (stage, horizon) combination would be inconsistent, or None."""
        stage, horizon = self._resolve(stage, horizon)
        if stage not in STAGE_NAMES:
            return f"stage must be 1, 2 or 3, not {stage}"
        if not 0 <= horizon <= self.max_horizon:
            return f"horizon must be in [0, {self.max_horizon}], not {horizon}"
        fixed = self.algorithm.fixed_stage
        if fixed is not None and stage != fixed:
            return f"algo={self.cfg.algo} plans for ever: its stage is fixed at {fixed}"
        if stage == FINETUNE and horizon != 0:
            return "stage 3 (fine-tuning) runs at horizon 0; set stage 2 to plan"
        if stage == IMITATION and horizon == 0:
            return "stage 2 (imitation) needs horizon >= 1; horizon 0 is stage 3"
        return None

    def set(self, stage: int | None = None, horizon: int | None = None) -> None:
        """Check and apply an external change; raises ValueError (nothing changes) if
        inconsistent. Setting horizon 0 during stage 2 ends imitation (stage 3), as the
        schedule would."""
        reason = self.check(stage, horizon)
        if reason:
            raise ValueError(reason)
        self.apply(stage, horizon)

    def apply(self, stage: int | None = None, horizon: int | None = None) -> None:
        """Apply a change that :meth:`check` has accepted (``Session.set_params`` validates
        the whole batch first, so the combination is checked once)."""
        self.state.stage, self.state.horizon = self._resolve(stage, horizon)
        self.state.since_change = 0
        self.state.change_step = self.state.env_steps

    def state_dict(self) -> dict:
        return asdict(self.state)

    def load_state_dict(self, state: dict) -> None:
        self.state = ScheduleState(**{k: int(v) for k, v in state.items()})
