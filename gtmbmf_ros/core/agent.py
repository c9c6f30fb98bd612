"""The GT-Mb-Mf agent: networks, optimisers, buffer and schedule behind a step-based API.

Both the in-process trainer and the ROS learner node drive it the same way, once per env step:
``observe(...)`` then ``update()``; ``end_episode()`` at each training episode's end.  Every
update re-reads the config and the schedule, so a live change (a ROS parameter) takes effect at
the next update.
"""
from __future__ import annotations

import collections
import copy
from typing import TYPE_CHECKING, Sequence

import numpy as np
import torch

from . import ddpg, sac
from .blend import blend_weight, blended_step, normalised_step, q_filter
from .algos import IMITATION, PRETRAIN, algorithm, learner_problem
from .config import Config, spec_by_name
from .device import resolve_device
from .model_learning import model_step, refresh_normalizers
from .networks import Actor, Critic, GaussianActor, SoftStateValue, WorldModel
from .planner import PlannerSettings, PlanResult, plan, shift_plan
from .replay_buffer import ReplayBuffer
from .schedule import PRETRAIN, Schedule

if TYPE_CHECKING:
    from .background_planner import BackgroundPlanner, OverlappedPlanner

LR_FIELDS = {"actor_lr": "opt_actor", "critic_lr": "opt_critic", "model_lr": "opt_model"}


class Agent:
    """Owns every learned piece of GT-Mb-Mf and the order in which they are updated.

    Networks, optimiser state, minibatches and the planner live on ``device`` (the config's
    ``device`` unless given); the replay buffer, the action box (``low``/``high``), the
    exploration noise and what ``act`` and ``actor_state`` return stay on the host.
    """

    def __init__(self, obs_dim: int, act_dim: int, act_low: np.ndarray, act_high: np.ndarray,
                 cfg: Config, seed: int = 0, device: str | None = None) -> None:
        self.cfg, self.obs_dim, self.act_dim = cfg, obs_dim, act_dim
        self.seed = seed
        self.algorithm = algorithm(cfg.schedule.algo)   # what to do in each stage
        problem = learner_problem(cfg)
        if problem:
            raise ValueError(problem)
        self.sac = cfg.learn.learner == "sac"
        self.device = resolve_device(cfg.trainer.device if device is None else device)
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        # a torch.Generator is bound to one device: the planner samples where it plans
        self.gen = torch.Generator(device=self.device).manual_seed(seed + 1)
        self.low = torch.as_tensor(act_low, dtype=torch.float32)
        self.high = torch.as_tensor(act_high, dtype=torch.float32)
        self._half = ((self.high - self.low) / 2).to(self.device)    # blend's action unit
        m, lc = cfg.model, cfg.learn
        # built on the host, then moved: the same seed gives the same initial weights anywhere
        actor_cls = GaussianActor if self.sac else Actor
        self.actor = actor_cls(obs_dim, act_dim, m.actor_hidden, self.low,
                               self.high).to(self.device)
        self.critic = Critic(obs_dim, act_dim, m.critic_hidden, lc.twin_critic or self.sac,
                             m.critic_layer_norm).to(self.device)
        # SAC has no target actor: where DDPG uses mu' (the planner's policy sequence), SAC
        # uses the online pi's mean; the name stays so both share one code path
        self.actor_t = self.actor if self.sac else copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_t = copy.deepcopy(self.critic).requires_grad_(False)
        self.model = WorldModel(obs_dim, act_dim, m.model_hidden,
                                m.termination_head).to(self.device)
        self.opt_actor = ddpg.adam(self.actor.parameters(), lc.actor_lr)
        self.opt_critic = ddpg.adam(self.critic.parameters(), lc.critic_lr)
        self.opt_model = ddpg.adam(self.model.parameters(), lc.model_lr)
        if self.sac:    # SAC's entropy coefficient, tuned at the actor's learning rate
            self.log_alpha = torch.tensor(float(np.log(sac.INITIAL_ALPHA)), device=self.device,
                                          requires_grad=True)
            self.opt_alpha = ddpg.adam([self.log_alpha], lc.actor_lr)
            self.target_entropy = sac.target_entropy(act_dim)
        self.buffer = ReplayBuffer(obs_dim, act_dim, lc.buffer_size)
        self.schedule = Schedule(cfg.schedule, max_horizon=int(spec_by_name()["horizon"].hi))
        self.env_steps = 0
        self.updates = 0
        self.critic_steps = 0     # policy_delay counts these
        self.last_losses: dict[str, float] = {}
        self._labels: tuple[torch.Tensor, torch.Tensor] | None = None   # plan_every sharing
        self._label_uses = 0
        # label_memory: the last planner calls' (states, labels), newest last
        self._label_memory: collections.deque[tuple[torch.Tensor, torch.Tensor]] = \
            collections.deque(maxlen=cfg.planner.label_memory)
        # cem/mppi acting: the previous env step's final mean, warm-starting the next step
        self._warm: torch.Tensor | None = None
        # plan_async (decoupled learners): labels from a planner thread instead of plan()
        self.background: BackgroundPlanner | None = None
        # plan_overlap: the planner calls of imitation on a thread, one call late (made at
        # the first call, so an agent that never imitates starts no thread)
        self.overlap: OverlappedPlanner | None = None

    # -- acting --------------------------------------------------------------------------
    @property
    def algo(self) -> str:
        return self.cfg.schedule.algo

    def random_phase(self) -> bool:
        """Stage 1 begins with uniformly random actions (Algorithm 1, line 4)."""
        return self.schedule.stage == PRETRAIN and self.env_steps < self.cfg.learn.random_steps

    def random_action(self) -> np.ndarray:
        return self.rng.uniform(self.low.numpy(), self.high.numpy()).astype(np.float32)

    @torch.no_grad()
    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """Action for one observation: random phase, the planner (if the algorithm acts with
        it) or mu(s); + noise when exploring."""
        if explore and self.random_phase():
            return self.random_action()
        s = torch.as_tensor(obs, dtype=torch.float32, device=self.device).unsqueeze(0)
        if self.algorithm.acts_with_planner:
            a = self._plan_to_act(s)
        elif self.sac and explore:      # SAC explores by sampling its policy
            eps = torch.as_tensor(self.rng.standard_normal(self.act_dim), dtype=torch.float32,
                                  device=self.device)
            return self.actor.sample(s, eps.unsqueeze(0))[0][0].cpu().numpy().astype(np.float32)
        else:
            a = self.actor(s)[0]
        a = a.cpu().numpy()
        if explore:
            return self.add_noise(a)
        return a.astype(np.float32)

    @property
    def alpha(self) -> float:
        """SAC's entropy coefficient now (NaN for ddpg)."""
        return float(self.log_alpha.detach().exp()) if self.sac else float("nan")

    def add_noise(self, a: np.ndarray) -> np.ndarray:
        half = (self.high - self.low).numpy() / 2
        noise = self.rng.normal(0.0, self.cfg.learn.exploration_noise, a.shape) * half
        return np.clip(a + noise, self.low.numpy(), self.high.numpy()).astype(np.float32)

    def plan(self, states: torch.Tensor, warm: torch.Tensor | None = None) -> PlanResult:
        """The planner at the live horizon and planner settings."""
        settings = PlannerSettings.from_config(self.cfg, self.schedule.horizon, self.low,
                                               self.high)
        value = SoftStateValue(self.actor, self.critic_t, self.alpha) if self.sac else None
        return plan(states, settings, self.model, self.actor, self.actor_t, self.critic_t,
                    self.gen, warm, value=value)

    def _plan_to_act(self, s: torch.Tensor) -> torch.Tensor:
        """The planner's action for the one state the env is in, warm-started (cem/mppi with
        plan_warm_start) from the previous step's plan of this episode, shifted by one step."""
        pc = self.cfg.planner
        keep = pc.planner != "random" and pc.plan_warm_start
        warm = None
        if keep and self._warm is not None:
            warm = shift_plan(self._warm, self.schedule.horizon)
        # plan(states) alone when there is nothing to warm-start from: the one-argument call
        # that wrappers of Agent.plan (spies, instrumented benches) are written for
        out = self.plan(s) if warm is None else self.plan(s, warm)
        self._warm = out.mean if keep else None
        return out.action[0]

    def start_episode(self) -> None:
        """The env was reset: a plan kept from the last episode no longer applies."""
        self._warm = None

    # -- learning ------------------------------------------------------------------------
    def observe(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray,
                terminated: bool, truncated: bool) -> None:
        self.buffer.add(obs, action, reward, next_obs, terminated, truncated,
                        self.schedule.episode)
        self.env_steps += 1

    def uses_model(self) -> bool:
        """The world model trains in this stage (while the algorithm can still use it)."""
        return self.algorithm.trains_model(self.schedule.stage)

    def update(self) -> dict[str, float]:
        """One env step's worth of updates (Algorithm 1, lines 18-27)."""
        lc = self.cfg.learn
        if len(self.buffer) < max(lc.learning_starts, 1):
            return {}
        losses: dict[str, float] = {}
        self._labels, self._label_uses = None, 0     # labels are shared within one env step
        if not self.schedule.imitating:     # labels from before a stage change never return
            self._label_memory.clear()
            if self.overlap is not None:
                self.overlap.drop()
        if self.background is not None:
            self.background.exchange()
        if self.uses_model() and lc.model_updates_per_step > 0:
            refresh_normalizers(self.model, self.buffer)
            for _ in range(lc.model_updates_per_step):
                losses.update(model_step(self.model, self.opt_model,
                                         self.buffer.sample(lc.batch_size, self.rng,
                                                            self.device)))
        if not self.algorithm.learns_actor_critic(self.cfg.planner.terminal_value):
            self.last_losses = losses
            return losses
        for _ in range(lc.updates_per_step):
            losses.update(self._actor_critic_step())
        self.updates += 1
        self.last_losses = losses
        return losses

    def _actor_critic_step(self) -> dict[str, float]:
        if self.sac:
            return self._sac_step()
        lc = self.cfg.learn
        batch = self.buffer.sample(lc.batch_size, self.rng, self.device)
        if self.algorithm.critic_target == "mve":
            target = ddpg.mve_target(batch, self.actor_t, self.critic_t, self.model, lc.gamma,
                                     lc.mve_horizon)
        else:
            target = ddpg.td_target(batch, self.actor_t, self.critic_t, lc.gamma,
                                    lc.target_noise)
        out = {"critic_loss": ddpg.critic_step(self.critic, self.opt_critic, batch, target)}
        self.critic_steps += 1
        if self.critic_steps % lc.policy_delay:
            return out
        if self.schedule.imitating and self._shaped_imitation:
            def ascend_q():
                q = self.critic(batch.obs, self.actor(batch.obs))
                return -q.mean(), q
            out.update(self._blended_step(batch, ascend_q))
        elif self.schedule.imitating:
            states, labels = self._imitation_batch(batch)
            out["imitation_loss"] = ddpg.imitation_step(self.actor, self.opt_actor, states,
                                                        labels)
        elif self._blend_carries_on:
            q = self.critic(batch.obs, self.actor(batch.obs))
            out["actor_loss"] = normalised_step(self.actor, self.opt_actor, -q.mean(), q)
        else:
            out["actor_loss"] = ddpg.dpg_step(self.actor, self.critic, self.opt_actor, batch.obs)
        ddpg.soft_update(self.actor_t, self.actor, lc.tau)
        ddpg.soft_update(self.critic_t, self.critic, lc.tau)
        return out

    def _sac_step(self) -> dict[str, float]:
        """SAC's update (SB3's order of the losses): the soft TD target at the alpha in force,
        the critic, then every policy_delay-th critic step the actor (SAC's loss, or imitation
        in stage 2), alpha and the critic's target. Alpha is tuned whenever the actor's loss
        has SAC's entropy term: in stage 3, and in stage 2 under ``blend_horizon`` once the
        model-free term is in (w < 1). The paper's imitation (w = 1) has none, so stage 2
        holds alpha there: tuning it against an std nothing trains would only drift it."""
        lc = self.cfg.learn
        batch = self.buffer.sample(lc.batch_size, self.rng, self.device)
        alpha = self.alpha
        target = sac.soft_td_target(batch, self.actor, self.critic_t, alpha, lc.gamma)
        out = {"critic_loss": ddpg.critic_step(self.critic, self.opt_critic, batch, target)}
        self.critic_steps += 1
        if self.critic_steps % lc.policy_delay:
            return out
        if self.schedule.imitating and self._shaped_imitation:
            drawn: list[torch.Tensor] = []      # the draws' log pi, if the SAC term was in

            def soft_policy_loss():
                a, log_prob = self.actor.sample(batch.obs)
                drawn.append(log_prob.detach())
                q = self.critic.value(batch.obs, a)
                return (alpha * log_prob - q).mean(), q
            out.update(self._blended_step(batch, soft_policy_loss))
            if drawn:
                out["alpha_loss"] = sac.alpha_step(self.log_alpha, self.opt_alpha, drawn[0],
                                                   self.target_entropy)
        elif self.schedule.imitating:
            states, labels = self._imitation_batch(batch)
            out["imitation_loss"] = sac.imitation_step(self.actor, self.opt_actor, states,
                                                       labels)
        else:
            if self._blend_carries_on:
                a, log_prob = self.actor.sample(batch.obs)
                q = self.critic.value(batch.obs, a)
                out["actor_loss"] = normalised_step(self.actor, self.opt_actor,
                                                    (alpha * log_prob - q).mean(), q)
                log_prob = log_prob.detach()
            else:
                out["actor_loss"], log_prob = sac.policy_step(self.actor, self.critic,
                                                              self.opt_actor, batch.obs, alpha)
            out["alpha_loss"] = sac.alpha_step(self.log_alpha, self.opt_alpha, log_prob,
                                               self.target_entropy)
            out["entropy"] = -log_prob.mean().item()
        out["alpha"] = self.alpha
        ddpg.soft_update(self.critic_t, self.critic, lc.tau)
        return out

    def _blended_step(self, batch, model_free) -> dict[str, float]:
        """Stage 2's actor step with ``blend_horizon``: imitation weighted by the live H
        against the learner's own loss ``model_free`` on the minibatch (core/blend.py)."""
        states, labels = self._imitation_batch(batch)
        weight = blend_weight(self.schedule.horizon, self.cfg.schedule.blend_horizon)
        keep = (q_filter(self.actor, self.critic.value, states, labels)
                if self.cfg.schedule.q_filter else None)
        out = blended_step(self.actor, self.opt_actor, states, labels, self._half, weight,
                           model_free, keep)
        if self.cfg.schedule.blend_horizon:
            out["imitation_weight"] = weight
        return out

    @property
    def _blend_carries_on(self) -> bool:
        """Stage 3 keeps the blend's H = 0 loss (core/blend.py): a method that imitates, with
        ``blend_horizon`` on, once imitation is over. Stage 1 is the learner's plain loss: no
        blend has come before it."""
        return (bool(self.cfg.schedule.blend_horizon) and IMITATION in self.algorithm.stages
                and not self.algorithm.acts_with_planner and self.schedule.stage != PRETRAIN)

    @property
    def _shaped_imitation(self) -> bool:
        """Stage 2's actor step goes through core/blend.py (else the paper's plain MSE)."""
        return bool(self.cfg.schedule.blend_horizon) or self.cfg.schedule.q_filter

    def _imitation_batch(self, batch) -> tuple[torch.Tensor, torch.Tensor]:
        """(states, planner labels) for one imitation step: the planner runs on the first
        plan_batch states of the minibatch at every plan_every-th actor update of an env step,
        and the updates in between fit that call's states and labels again."""
        pc = self.cfg.planner
        if self.background is not None and self._label_memory:
            # the planner thread's newest plans (plan_every does not apply: they come as
            # fast as it makes them); only a stage's first step waits for a plan of its own
            return (torch.cat([s for s, _ in self._label_memory]),
                    torch.cat([a for _, a in self._label_memory]))
        if self._labels is None or self._label_uses % pc.plan_every == 0:
            states = batch.obs[:pc.plan_batch] if pc.plan_batch else batch.obs
            prev = self._overlapped().swap(states) if pc.plan_overlap else None
            self._labels = prev if prev is not None else (states, self.plan(states).action)
            self._remember_labels(self._labels, pc.label_memory)
        self._label_uses += 1
        if len(self._label_memory) <= 1:
            return self._labels
        return (torch.cat([s for s, _ in self._label_memory]),
                torch.cat([a for _, a in self._label_memory]))

    def _overlapped(self) -> OverlappedPlanner:
        if self.overlap is None:
            from .background_planner import OverlappedPlanner
            # its own generator: the in-place planner's draws stay what they are
            self.overlap = OverlappedPlanner(self, seed=self.seed + 2)
        return self.overlap

    def close(self) -> None:
        """Stop the planner threads, if any (the agent can still be used: plan_overlap
        starts its thread again at the next planner call)."""
        for name in ("background", "overlap"):
            if getattr(self, name) is not None:
                getattr(self, name).close()
                setattr(self, name, None)

    def _remember_labels(self, labels: tuple[torch.Tensor, torch.Tensor], size: int) -> None:
        """Keep the newest call's labels among the last ``size`` (a live change of
        label_memory takes effect at the next planner call)."""
        if self._label_memory.maxlen != size:
            self._label_memory = collections.deque(self._label_memory, maxlen=size)
        self._label_memory.append(labels)

    def end_episode(self, clock: int | None = None) -> None:
        """A training episode ended; ``clock``: what the schedule's step-counted knobs count
        (``schedule_clock``), the env steps if not given."""
        self._warm = None
        self.schedule.end_episode(self.env_steps if clock is None else clock)

    # -- live changes --------------------------------------------------------------------
    def set_param(self, name: str, value) -> None:
        """Apply a live change of a config field (validated by ``Session.set_params``; checked
        again here, so a direct caller cannot break the config). The stage and the live H are
        the schedule's state, not config fields: ``Session.set_params`` moves them."""
        if name in ("stage", "horizon"):
            raise ValueError(f"{name} is the schedule's state: set it with Session.set_params")
        self.cfg.set_flat(name, value)
        if name in LR_FIELDS:
            for opt in self._optimisers(name):
                for group in opt.param_groups:
                    group["lr"] = float(value)

    def _optimisers(self, lr_field: str) -> list[torch.optim.Optimizer]:
        """The optimisers a learning-rate field drives (SAC's alpha follows actor_lr)."""
        opts = [getattr(self, LR_FIELDS[lr_field])]
        if self.sac and lr_field == "actor_lr":
            opts.append(self.opt_alpha)
        return opts

    # -- state ---------------------------------------------------------------------------
    def actor_state(self) -> dict[str, torch.Tensor]:
        """A host copy of the actor's weights (what goes on the wire), whatever the device."""
        return {k: v.detach().to("cpu", copy=True) for k, v in self.actor.state_dict().items()}

    def state_dict(self, exclude_rows: Sequence[int] = ()) -> dict:
        """Everything learned and counted. ``exclude_rows``: buffer row numbers to leave out
        (an open episode's), counted out of ``env_steps`` too; the networks keep what they
        learned from them. Tensors are the live ones: copy before training goes on."""
        nets = ("actor", "critic", "actor_t", "critic_t", "model",
                "opt_actor", "opt_critic", "opt_model")
        return {
            **{n: getattr(self, n).state_dict() for n in nets},
            **({"sac": {"log_alpha": self.log_alpha.detach().clone(),
                        "opt_alpha": self.opt_alpha.state_dict()}} if self.sac else {}),
            "buffer": self.buffer.state_dict(exclude=exclude_rows),
            "schedule": self.schedule.state_dict(),
            # label_memory spans env steps: kept, so a resumed run fits what it would have
            "label_memory": [{"states": st, "labels": a} for st, a in self._label_memory],
            # plan_overlap: the call in flight and the worker's generator, for an exact resume
            **({"plan_overlap": self.overlap.state_dict()} if self.overlap is not None
               and self.schedule.imitating else {}),
            "counters": {"env_steps": self.env_steps - len(set(exclude_rows)),
                         "updates": self.updates, "critic_steps": self.critic_steps},
            "rng": {"numpy": self.rng.bit_generator.state, "planner": self.gen.get_state(),
                    "planner_device": self.gen.device.type, "torch": torch.get_rng_state(),
                    **({"cuda": torch.cuda.get_rng_state(self.device)}
                       if self.device.type == "cuda" else {})},
        }

    def load_state_dict(self, state: dict) -> None:
        for n in ("actor", "critic", "actor_t", "critic_t", "model",
                  "opt_actor", "opt_critic", "opt_model"):
            getattr(self, n).load_state_dict(state[n])
        if self.sac:
            with torch.no_grad():
                self.log_alpha.copy_(state["sac"]["log_alpha"])
            self.opt_alpha.load_state_dict(state["sac"]["opt_alpha"])
        self.buffer.load_state_dict(state["buffer"])
        self.schedule.load_state_dict(state["schedule"])
        self._label_memory = collections.deque(
            ((m["states"].to(self.device), m["labels"].to(self.device))
             for m in state.get("label_memory", ())), maxlen=self.cfg.planner.label_memory)
        if "plan_overlap" in state and self.cfg.planner.plan_overlap:
            self._overlapped().load_state_dict(state["plan_overlap"])
        elif self.overlap is not None:
            self.overlap.drop()
        self.env_steps = int(state["counters"]["env_steps"])
        self.updates = int(state["counters"]["updates"])
        self.critic_steps = int(state["counters"].get("critic_steps", self.updates))
        # Modules and optimisers copy onto this agent's device, so a checkpoint loads across
        # devices. A generator's state only fits a generator of the same device type (CPU:
        # Mersenne twister, CUDA: Philox): across devices the planner keeps its fresh seed.
        rng = state["rng"]
        self.rng.bit_generator.state = rng["numpy"]
        if rng.get("planner_device", "cpu") == self.gen.device.type:
            self.gen.set_state(rng["planner"])
        torch.set_rng_state(rng["torch"])
        if "cuda" in rng and self.device.type == "cuda":
            torch.cuda.set_rng_state(rng["cuda"], self.device)
        for name in LR_FIELDS:   # the config in force now decides learning rates
            for opt in self._optimisers(name):
                for group in opt.param_groups:
                    group["lr"] = getattr(self.cfg.learn, name)
