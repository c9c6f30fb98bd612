"""The GT-Mb-Mf stage/horizon schedule as a small pure object.

Stage 1: model-free pre-training (E_p episodes); stage 2: model-based imitation at horizon H,
which drops by 1 every E_rd episodes; stage 3: model-free fine-tuning (H = 0).  Its state can be
read, set from outside (ROS parameters) and saved; a change takes effect at the next update
because the agent reads the schedule on every update.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

from .config import ScheduleConfig

PRETRAIN, IMITATION, FINETUNE = 1, 2, 3
STAGE_NAMES = {PRETRAIN: "pretrain", IMITATION: "imitation", FINETUNE: "finetune"}


@dataclass
class ScheduleState:
    episode: int = 0          # finished training episodes
    stage: int = PRETRAIN
    horizon: int = 0          # current planning horizon H
    since_change: int = 0     # stage-2 episodes since H last changed


class Schedule:
    """Walks stages and horizon episode by episode, per the configured algorithm."""

    def __init__(self, cfg: ScheduleConfig, max_horizon: int = 50) -> None:
        self.cfg = cfg
        self.max_horizon = max_horizon
        self.state = ScheduleState(horizon=cfg.horizon)
        if cfg.algo == "mpc":            # pure MPC: plan at a fixed H for ever
            self.state.stage = IMITATION
        elif cfg.pretrain_episodes == 0:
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
        """Stage 2 with H > 0: the actor imitates the planner."""
        return self.cfg.algo != "mpc" and self.stage == IMITATION and self.horizon > 0

    # -- advancing -----------------------------------------------------------------------
    def _enter_imitation(self) -> None:
        uses_planner = self.cfg.algo in ("gtmbmf", "mbmf")
        self.state.since_change = 0
        if uses_planner and self.state.horizon > 0:
            self.state.stage = IMITATION
        else:
            self.state.stage, self.state.horizon = FINETUNE, 0

    def end_episode(self) -> None:
        """Count one finished training episode and apply Algorithm 1's transitions."""
        st, cfg = self.state, self.cfg
        st.episode += 1
        if cfg.algo == "mpc":
            return
        if st.stage == PRETRAIN:
            if st.episode >= cfg.pretrain_episodes:
                self._enter_imitation()
            return
        if st.stage == IMITATION:
            st.since_change += 1
            period = cfg.imitation_episodes if cfg.algo == "mbmf" else cfg.reduce_every
            if st.since_change >= period:
                st.since_change = 0
                st.horizon = 0 if cfg.algo == "mbmf" else st.horizon - 1
                if st.horizon == 0:
                    st.stage = FINETUNE

    # -- setting from outside ------------------------------------------------------------
    def _resolve(self, stage: int | None, horizon: int | None) -> tuple[int, int]:
        """The (stage, horizon) a change means; horizon 0 alone in stage 2 ends imitation."""
        if stage is None and horizon == 0 and self.stage == IMITATION and self.cfg.algo != "mpc":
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
        if self.cfg.algo == "mpc" and stage != IMITATION:
            return "algo=mpc plans for ever: its stage is fixed at 2"
        if stage == FINETUNE and horizon != 0:
            return "stage 3 (fine-tuning) runs at horizon 0; set stage 2 to plan"
        if stage == IMITATION and horizon == 0:
            return "stage 2 (imitation) needs horizon >= 1; horizon 0 is stage 3"
        return None

    def set(self, stage: int | None = None, horizon: int | None = None) -> None:
        """Apply an external change; raises ValueError (nothing changes) if inconsistent.

        Setting horizon 0 during stage 2 ends imitation (stage 3), as the schedule would.
        """
        reason = self.check(stage, horizon)
        if reason:
            raise ValueError(reason)
        self.state.stage, self.state.horizon = self._resolve(stage, horizon)
        self.state.since_change = 0

    def state_dict(self) -> dict:
        return asdict(self.state)

    def load_state_dict(self, state: dict) -> None:
        self.state = ScheduleState(**{k: int(v) for k, v in state.items()})
