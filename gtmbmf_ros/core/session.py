"""One learning session: transitions from named sources in; updates, logs and checkpoints out.

Both ways of training drive a :class:`Session`: the in-process trainer (``core/trainer.py``:
one source, its env) and the learner node (``nodes/learner.py``: one source per sim
namespace). The session owns the agent, the run directory (``episodes.csv``, ``evals.csv``,
``checkpoint.pt``), per-source episode and evaluation bookkeeping, the end of the run, live
parameter changes and the one checkpoint format. It publishes nothing: each call returns a
:class:`Due` saying what the caller should do now (publish the actor, publish a source's
progress, write a checkpoint payload, print a progress line).

Pacing. ``lockstep=True`` (the trainer, lockstep sims): ``ingest`` of a training transition
is ``observe`` + one ``update()`` + the episode's end, in that order, exactly the in-process
algorithm. ``lockstep=False`` (real-time sources): ``ingest`` only puts the row in the buffer
and does the bookkeeping; the caller's training thread calls :meth:`Session.train_step`,
which runs one ``update()`` per ingested training transition at most.

Checkpoints hold whole episodes only: the rows of every source's open training episode are
left out (and counted out of the step counts), so after any stop the buffer holds exactly the
steps of the episodes in ``episodes.csv`` and a resumed source runs its open episode again,
from its start, once. Calls are not thread-safe: the caller serialises them (the learner node
holds one lock), so a live change never lands inside an update.
"""
from __future__ import annotations

import copy
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import yaml

from .agent import Agent
from .background_planner import BackgroundPlanner
from .bookkeeping import SourceState, check_sequence
from .checkpoint import (FORMAT, CheckpointError, CheckpointWriteError, load_checkpoint,
                         save_checkpoint, stale_temps)
from .config import Config, spec_by_name, to_dict
from .device import bf16_matmul_native
from .episodes import Episode, EpisodePlan
from .policy import actor_meta
from .records import (DEFAULT_SOURCE, ActorWeights, Due, EnvSpaces, Log,  # noqa: F401 (API)
                      PrintLog, SourceProgress, Transition, env_spaces, source_key)
from .results import CsvLog, plot_learning_curve
from .resume import check_compatible, from_v1
from .run_dir import CHECKPOINT, SessionError, open_run_dir, previous_run  # noqa: F401 (API)
from .schedule import STAGE_NAMES

EPISODE_FIELDS = ["episode", "env_steps", "return", "length", "stage", "horizon", "wall_s",
                  "source"]
EVAL_FIELDS = ["episode", "env_steps", "eval_return", "eval_std", "stage", "horizon", "source"]
REPORT_EVERY_S = 10.0
UTD_WINDOW_S, UTD_SAMPLE_S = 10.0, 0.5


@dataclass
class Source:
    name: str
    episode_plan: EpisodePlan
    state: SourceState = field(default_factory=SourceState)


def _fmt_duration(s: float | None) -> str:
    if s is None or not np.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Session:
    """Turns transitions from named sources into agent updates, logs and checkpoints."""

    def __init__(self, cfg: Config, spaces: EnvSpaces, sources: Sequence[str] = (DEFAULT_SOURCE,),
                 *, out_dir: str | Path | None = None, lockstep: bool = True,
                 prefill: Iterable[str] = (), log: Log | None = None,
                 clock: Callable[[], float] = time.monotonic, save_config: bool = False,
                 weights_every: int = 10, weights_period_s: float | None = None,
                 max_owed_updates: int = 0, report_every_s: float = REPORT_EVERY_S,
                 plan_async: bool = False) -> None:
        tc = cfg.trainer
        if len(set(sources)) != len(sources) or not sources:
            raise SessionError(f"sources must be distinct and at least one: {list(sources)}")
        if plan_async and lockstep:
            raise SessionError("plan_async needs a decoupled learner (decoupled: true): "
                               "lockstep training plans in the update, as the trainer does "
                               "(plan_overlap: true puts that planner on a thread, "
                               "reproducibly)")
        if plan_async and cfg.planner.plan_overlap:
            raise SessionError("plan_async and plan_overlap are two ways to put the planner "
                               "on a thread: set one of them")
        self.cfg, self.spaces, self.lockstep = cfg, spaces, lockstep
        self.log = log or PrintLog()
        self.clock = clock
        self.out = Path(out_dir or tc.out_dir)
        resume_from = open_run_dir(self.out, tc.resume, tc.overwrite)
        self.out.mkdir(parents=True, exist_ok=True)
        self.ckpt_path = self.out / CHECKPOINT
        for tmp in stale_temps(self.ckpt_path):
            self.log.warning(f"removing {tmp} (a checkpoint write that never finished; "
                             f"{self.ckpt_path.name} is intact)")
            tmp.unlink(missing_ok=True)
        self.agent = Agent(*spaces, cfg, seed=tc.seed)
        if cfg.planner.plan_precision == "bf16" and not bf16_matmul_native(self.agent.device):
            self.log.warning("plan_precision bf16: this CPU has no bfloat16 matmul units (AMX, "
                             "AVX512-BF16), so the planner runs slower than with "
                             "plan_precision fast")
        self.sources = {name: Source(name, EpisodePlan(tc)) for name in sources}
        self.weights_every = weights_every
        self.weights_period_s = weights_period_s    # None: by update count only
        self.report_every_s = report_every_s
        self.weights_version = 0
        self.owed = 0                     # updates owed to ingested transitions (not lockstep)
        # a cap on the debt (0: none), so that on a CPU slower than the robot the learner
        # trails it by a bounded number of updates instead of a growing one; what is over
        # the cap is forgiven (never run) and counted
        self.forgiven = 0
        self.max_owed_updates = max_owed_updates
        self.best_eval = float("-inf")
        self.last_eval: tuple[float, int] | None = None     # (mean, env steps)
        self._checkpoint_owed = False
        self._finished = False
        wall_s, keep = 0.0, (None, None)
        if resume_from is not None:
            wall_s, keep = self._restore(resume_from)
        elif prefill:
            from ..bags.replay import prefill_buffer
            counts = prefill_buffer(self.agent.buffer, list(prefill), log=self.log.info)
            self.log.info(f"pre-filled from bags: {counts}")
        self.episodes = CsvLog(self.out / "episodes.csv", EPISODE_FIELDS, keep[0])
        self.evals = CsvLog(self.out / "evals.csv", EVAL_FIELDS, keep[1])
        for log_, want in ((self.episodes, keep[0]), (self.evals, keep[1])):
            if want is not None and log_.rows < want:
                self.log.warning(f"{log_.path} holds {log_.rows} of the checkpoint's {want} rows")
        if save_config:
            (self.out / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
        self._t0 = clock() - wall_s
        self._report_at, self._report_steps = clock(), self.agent.env_steps
        self._weights_at, self._weights_updates = clock(), self.agent.updates
        # (time, env steps, critic steps) every UTD_SAMPLE_S: the achieved UTD of the last
        # UTD_WINDOW_S seconds
        self._utd: deque = deque([(clock(), self.agent.env_steps, self.agent.critic_steps)])
        self._live = self.live()
        # last: a run directory that cannot open leaves no thread behind
        if plan_async:
            self.agent.background = BackgroundPlanner(self.agent, seed=tc.seed + 2)

    # -- reading -------------------------------------------------------------------------
    def episode_plan(self, source: str = DEFAULT_SOURCE) -> EpisodePlan:
        """Which episode the source runs next (the trainer follows it; a sim has its own)."""
        return self.sources[source].episode_plan

    @property
    def finished(self) -> bool:
        return all(s.episode_plan.next() is None for s in self.sources.values())

    def wall_s(self) -> float:
        """Seconds of training so far, across resumes."""
        return self.clock() - self._t0

    def live(self) -> dict[str, int]:
        """The schedule's stage and H: what the ROS parameters of the same names show."""
        sch = self.agent.schedule
        return {"stage": sch.stage, "horizon": sch.horizon}

    def progress(self, source: str) -> SourceProgress:
        src = self.sources[source]
        st, order = src.state, src.episode_plan
        episodes, steps = order.train_episodes, order.train_steps
        if st.open_episode is not None and not st.open_eval:
            episodes, steps = episodes + 1, steps + st.ep_length
            every = self.cfg.trainer.eval_every
            eval_due = bool(every) and episodes % every == 0
        else:
            eval_due = order.eval_due
        return SourceProgress(st.ingested, self.agent.schedule.episode, episodes, steps,
                              eval_due)

    def status(self) -> dict[str, Any]:
        a, sch = self.agent, self.agent.schedule
        states = [s.state for s in self.sources.values()]
        values = {"stage": sch.stage, "stage_name": STAGE_NAMES[sch.stage],
                  "horizon": sch.horizon, "e_rd": self.cfg.schedule.reduce_every,
                  "episode": sch.episode, "buffer_size": len(a.buffer),
                  "env_steps": a.env_steps, "updates": a.updates,
                  "eval_return": self.last_eval[0] if self.last_eval else float("nan"),
                  "weights_version": self.weights_version,
                  "lost": sum(s.lost for s in states),
                  "broken_episodes": sum(s.broken_episodes for s in states),
                  "sim_restarts": sum(s.restarts for s in states),
                  "utd": a.critic_steps / a.env_steps if a.env_steps else 0.0,
                  "utd_10s": self.recent_utd(), "backlog": self.owed,
                  "forgiven_updates": self.forgiven,
                  "weights_age_s": round(self.clock() - self._weights_at, 3), **a.last_losses}
        if a.background is not None:
            values["async_plans"] = a.background.plans
        if a.overlap is not None:
            values["overlap_plans"] = a.overlap.worker.calls
        if len(self.sources) > 1:
            for s in self.sources.values():
                values[f"ingested{s.name}"] = s.state.ingested
        return values

    def recent_utd(self) -> float:
        """Critic (gradient) steps per training transition over the last 10 s: the achieved
        update-to-data ratio (inf: catching up with no new data; nan: idle)."""
        self._sample_utd()
        t, steps, crit = self._utd[0]
        a = self.agent
        if a.env_steps > steps:
            return (a.critic_steps - crit) / (a.env_steps - steps)
        return float("inf") if a.critic_steps > crit else float("nan")

    def _sample_utd(self) -> None:
        now, a = self.clock(), self.agent
        if now - self._utd[-1][0] >= UTD_SAMPLE_S:
            self._utd.append((now, a.env_steps, a.critic_steps))
        while len(self._utd) > 1 and self._utd[1][0] <= now - UTD_WINDOW_S:
            self._utd.popleft()

    def actor_weights(self) -> ActorWeights:
        """The actor to publish now (a copy), under the next version number."""
        self._weights_at, self._weights_updates = self.clock(), self.agent.updates
        self.weights_version += 1
        state = {k: v.numpy() for k, v in self.agent.actor_state().items()}
        return ActorWeights(self.weights_version, actor_meta(self.agent), state)

    # -- transitions in ------------------------------------------------------------------
    def ingest(self, source: str, t: Transition) -> Due:
        """One transition of ``source`` (in its arrival order)."""
        src = self.sources[source]
        st, a = src.state, self.agent
        due = Due(source)
        if t.seq is not None and check_sequence(st, t.seq) == "restart":
            st.restarts += 1
            self.log.warning(f"{source_key(source)}: seq went back to {t.seq}: sim restarted")
            if st.open_episode is not None:      # even if the new sim reuses its index
                self._close_broken(src, due)
            self._drop_partial_eval(src, "its sim restarted")
        elif st.open_episode is not None and (
                (t.episode, t.eval) != (st.open_episode, st.open_eval) or t.step == 0):
            self._close_broken(src, due)         # reset, or the sim started it again
        total = self.cfg.trainer.total_steps
        if not t.eval and st.open_episode is None and src.episode_plan.train_steps >= total:
            self._past_budget(src)
            return self._after(due)
        if not t.eval and (st.eval_returns or src.episode_plan.eval_due):
            self._drop_partial_eval(src, "its source went on training")
            src.episode_plan.skip_pending_eval()
        st.open_episode, st.open_eval = t.episode, t.eval
        st.ep_return += t.reward
        st.ep_length += 1
        if t.eval:
            if t.done:
                self._end_eval_episode(src, due)
            return self._after(due)
        before = (a.random_phase(), a.schedule.stage)
        # the budget is the session's: the row that reaches total_steps ends the episode, as
        # the trainer cuts it, whatever the source thinks (a sim that followed a stale count)
        cut = src.episode_plan.train_steps + st.ep_length >= total and not t.terminated
        st.open_rows.append(a.buffer.added)
        a.observe(t.obs, t.action, t.reward, t.next_obs, t.terminated, t.truncated or cut)
        st.ingested += 1
        if self.lockstep:
            self._update(due)
        else:
            self.owed += 1
            self._forgive_over_cap()
        if t.done or cut:
            self._end_train_episode(src, due)
        if before != (a.random_phase(), a.schedule.stage):
            due.weights = True
        due.progress = self.progress(source)
        return self._after(due)

    @property
    def max_owed_updates(self) -> int:
        return self._max_owed

    @max_owed_updates.setter
    def max_owed_updates(self, n: int) -> None:
        self._max_owed = int(n)
        self._forgive_over_cap()        # a lower cap set live applies now, not at the next row

    def _forgive_over_cap(self) -> None:
        if 0 < self._max_owed < self.owed:
            self.forgiven += self.owed - self._max_owed
            self.owed = self._max_owed

    def close(self) -> None:
        """Stop the planner thread, if any (the caller has stopped calling train_step)."""
        self.agent.close()

    def train_step(self) -> Due | None:
        """One ``update()`` owed to an ingested transition (``lockstep=False``), or None when
        the updates have caught up with the transitions: at most one ``update()``
        (``updates_per_step`` gradient steps) per training transition, ever."""
        if self.owed <= 0:
            return None
        self.owed -= 1
        due = Due()
        self._update(due)
        return self._after(due)

    def _update(self, due: Due) -> None:
        a = self.agent
        n = a.updates
        a.update()
        if a.updates != n and a.updates % self.weights_every == 0:
            due.weights = True
        elif self.weights_period_s is not None and a.updates > self._weights_updates and \
                self.clock() - self._weights_at >= self.weights_period_s:
            due.weights = True          # slow updates: fresh weights at least this often

    def _after(self, due: Due) -> Due:
        due.schedule_changed = self._sync_live()
        due.report = self.report()
        self._sample_utd()
        return due

    def _sync_live(self) -> bool:
        """After a schedule change: True, and the config's ``horizon`` shows the live H (the
        schedule holds it; the config and the ROS parameter only mirror it)."""
        live = self.live()
        if live == self._live:
            return False
        self._live = live
        self.cfg.schedule.horizon = live["horizon"]
        return True

    # -- episodes ------------------------------------------------------------------------
    def _close_broken(self, src: Source, due: Due) -> None:
        """The stream moved on without ending the open episode (sim restart or reset): a
        training episode keeps its transitions and is closed as if truncated."""
        st = src.state
        st.broken_episodes += 1
        self.log.warning(f"{source_key(src.name)}: episode {st.open_episode} ended without a "
                         f"final transition: kept its {st.ep_length} steps")
        if st.open_eval:
            st.close_episode()
            self._drop_partial_eval(src, "an evaluation episode was cut")
            return
        self._end_train_episode(src, due)

    def schedule_clock(self) -> int:
        """What the step-counted schedule knobs count now: the training transitions, or
        (``schedule_clock: updates``) those the learner has trained on: not owed, not
        forgiven. In lockstep both are the env steps."""
        a = self.agent
        if self.cfg.schedule.schedule_clock == "updates":
            return a.env_steps - self.owed - self.forgiven
        return a.env_steps

    def _past_budget(self, src: Source) -> None:
        """A training row after this source's budget is booked: not learned from, so the
        run ends on exactly ``total_steps`` (the source's count was behind the session's)."""
        st = src.state
        st.past_budget += 1
        if st.past_budget == 1:
            self.log.warning(f"{source_key(src.name)}: training transitions after its "
                             f"{self.cfg.trainer.total_steps} steps are booked: ignored "
                             "(its sim counted fewer; it follows learner_progress)")

    def _drop_partial_eval(self, src: Source, why: str) -> None:
        st = src.state
        if st.eval_returns:
            self.log.warning(f"{source_key(src.name)}: discarding a partial evaluation block "
                             f"({len(st.eval_returns)} episodes): {why}")
        st.eval_returns = []
        if src.episode_plan.eval_due:        # the whole block is run again
            order = src.episode_plan
            order.resume(order.train_episodes, order.train_steps, True)

    def _end_train_episode(self, src: Source, due: Due) -> None:
        st, a, sch = src.state, self.agent, self.agent.schedule
        row = {"episode": sch.episode, "env_steps": a.env_steps, "return": st.ep_return,
               "length": st.ep_length, "stage": sch.stage, "horizon": sch.horizon,
               "wall_s": round(self.wall_s(), 3), "source": src.name}
        self.episodes.write(row)
        a.end_episode(self.schedule_clock())
        src.episode_plan.done(Episode(False, src.episode_plan.train_episodes, 0), st.ep_length)
        st.close_episode()
        due.episode = row
        self.log.info(f"episode {row['episode']} return {row['return']:8.1f} stage "
                      f"{row['stage']} H {row['horizon']} steps {row['env_steps']}"
                      + (f" ({src.name})" if len(self.sources) > 1 else ""))
        every = self.cfg.trainer.checkpoint_every
        if every and sch.episode % every == 0:
            self._checkpoint_owed = True
        self._at_rest(src, due)

    def _end_eval_episode(self, src: Source, due: Due) -> None:
        st, a, sch = src.state, self.agent, self.agent.schedule
        st.eval_returns.append(st.ep_return)
        st.close_episode()
        src.episode_plan.done(Episode(True, src.episode_plan.eval_blocks, 0), 0)
        n = self.cfg.trainer.eval_episodes
        if len(st.eval_returns) < n:
            return
        returns, st.eval_returns = st.eval_returns, []
        if src.episode_plan.eval_due:       # a block the episode plan had only partly counted
            src.episode_plan.skip_pending_eval()
        mean, std = float(np.mean(returns)), float(np.std(returns))
        row = {"episode": sch.episode, "env_steps": a.env_steps, "eval_return": mean,
               "eval_std": std, "stage": sch.stage, "horizon": sch.horizon,
               "source": src.name}
        self.evals.write(row)
        self.last_eval = (mean, a.env_steps)
        self.best_eval = max(self.best_eval, mean)
        due.evaluation = row
        self.log.info(f"eval after {a.env_steps} steps: {mean:8.1f}"
                      + (f" ({src.name})" if len(self.sources) > 1 else ""))
        self._at_rest(src, due)

    def _at_rest(self, src: Source, due: Due) -> None:
        """Between two of the source's episodes: an owed checkpoint is taken once the
        evaluation block that follows a training episode is done (so it includes it)."""
        if src.episode_plan.eval_due:
            return
        if self._checkpoint_owed:
            self._checkpoint_owed = False
            due.checkpoint = self.snapshot()
        if not self._finished and self.finished:
            self._finished = due.finished = True
            owed = (f"; {self.owed} updates owed, training on until they have run"
                    if self.owed else "")
            if self.forgiven:
                owed += f"; {self.forgiven} updates forgiven over max_owed_updates"
            self.log.info(f"run complete: {self.agent.env_steps} training steps{owed}")

    # -- progress line -------------------------------------------------------------------
    def report(self, force: bool = False) -> str | None:
        """The progress line, once every ``report_every_s`` seconds (or now if ``force``)."""
        now = self.clock()
        dt = now - self._report_at
        if not force and (dt < self.report_every_s or self._finished):
            return None
        a, sch = self.agent, self.agent.schedule
        total = self.cfg.trainer.total_steps * len(self.sources)
        rate = (a.env_steps - self._report_steps) / dt if dt > 0 else 0.0
        eta = (total - a.env_steps) / rate if rate > 0 else None
        self._report_at, self._report_steps = now, a.env_steps
        ev = (f"last eval {self.last_eval[0]:.1f} at {self.last_eval[1]} steps"
              if self.last_eval else "no eval yet")
        line = (f"progress: {a.env_steps}/{total} env steps "
                f"({100 * a.env_steps / max(total, 1):.0f}%), {rate:.1f} steps/s, "
                f"ETA {_fmt_duration(eta)}, stage {sch.stage} ({STAGE_NAMES[sch.stage]}), "
                f"H {sch.horizon}, {ev}")
        if not self.lockstep:
            line += f", UTD {self.recent_utd():.2f} (10 s), {self.owed} updates owed"
            if self.forgiven:
                line += f" ({self.forgiven} forgiven over the cap)"
        return line

    # -- live parameters -----------------------------------------------------------------
    def set_params(self, changes: Mapping[str, Any]) -> str | None:
        """Validate a batch of live changes once, as a whole, and apply it; returns why it is
        refused (nothing changes) or None. Names: config fields that are not read-only, and
        ``stage``. ``stage``/``horizon`` move the schedule (H 0 alone in stage 2 ends
        imitation); the rest go to the agent's config. In force from the next update."""
        specs = spec_by_name()
        sched: dict[str, int] = {}
        for name, value in changes.items():
            if name in ("stage", "horizon"):
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    return f"{name}: expected int, got {type(value).__name__}"
                sched[name] = int(value)
                continue
            spec = specs.get(name)
            if spec is None:
                return f"{name}: not a parameter of the learning session"
            if spec.read_only:
                return f"{name} is read-only (fixed when the run starts)"
            reason = spec.check(value)
            if reason:
                return reason
        sch = self.agent.schedule
        if sched:
            reason = sch.check(sched.get("stage"), sched.get("horizon"))
            if reason:
                return reason
        for name, value in changes.items():
            if name not in sched:
                self.agent.set_param(name, list(value) if isinstance(value, tuple) else value)
        if sched:
            sch.apply(**sched)                 # checked above, with the rest of the batch
            self.log.info(f"schedule set from outside: stage {sch.stage}, H {sch.horizon}")
            self._sync_live()
        return None

    # -- checkpoints ---------------------------------------------------------------------
    def snapshot(self) -> dict:
        """The checkpoint payload now, as a copy (training may go on meanwhile): whole
        episodes only, see the module docstring."""
        a = self.agent
        open_rows = [i for s in self.sources.values() for i in s.state.open_rows]
        agent = a.state_dict(exclude_rows=open_rows)
        buffer = agent.pop("buffer")           # already a fresh copy
        sources = {}
        for s in self.sources.values():
            sources[source_key(s.name)] = {**s.episode_plan.state_dict(),
                                           "ingested": s.state.ingested - len(s.state.open_rows)}
        payload = copy.deepcopy({
            "config": to_dict(self.cfg),
            "env": {"env_id": self.cfg.trainer.env_id, "obs_dim": self.spaces.obs_dim,
                    "act_dim": self.spaces.act_dim},
            "agent": agent,
            "session": {"wall_s": round(self.wall_s(), 3),
                        "weights_version": self.weights_version,
                        "episodes": self.episodes.rows, "evals": self.evals.rows,
                        "best_eval": self.best_eval,
                        "last_eval": list(self.last_eval) if self.last_eval else None,
                        "owed": max(self.owed - len(open_rows), 0),
                        "forgiven": self.forgiven,
                        "left_out": {source_key(s.name): len(s.state.open_rows)
                                     for s in self.sources.values() if s.state.open_rows},
                        "sources": sources}})
        payload["agent"]["buffer"] = buffer
        return payload

    def save(self, payload: dict, final: bool = False) -> bool:
        """Write a snapshot to checkpoint.pt (the slow, fsync'd part: no lock needed). A full
        disk is one error line and the previous checkpoint stays; returns whether it wrote."""
        try:
            save_checkpoint(self.ckpt_path, payload)
        except CheckpointWriteError as exc:
            self.log.error(str(exc))
            return False
        if final:
            s, c = payload["session"], payload["agent"]["counters"]
            # the source of this node's own namespace ('.') needs no name in a log line
            left = "".join(f"; the unfinished episode{'' if k == '.' else ' of ' + k} ({n} "
                           "steps) is left out and runs again on resume"
                           for k, n in s.get("left_out", {}).items())
            self.log.info(f"final checkpoint written: {self.ckpt_path} ({s['episodes']} "
                          f"episodes, {c['env_steps']} env steps){left}")
        return True

    def plot(self) -> None:
        try:
            plot_learning_curve(self.out / "episodes.csv", self.out / "evals.csv",
                                self.out / "curve.png", config=self.cfg)
        except Exception as exc:  # a plot must never cost the run its other outputs
            self.log.warning(f"plot failed: {exc}")

    def _restore(self, path: Path) -> tuple[float, tuple[int, int]]:
        """Load ``path`` into the agent and the sources; returns (wall_s, (episode rows,
        eval rows) to keep). Anything incompatible or unreadable: one-line SessionError."""
        try:
            payload = load_checkpoint(path)
        except CheckpointError as exc:
            raise SessionError(str(exc)) from None
        try:
            check_compatible(payload, path, self.cfg, self.spaces)
            state = (payload["session"] if payload["format"] == FORMAT
                     else from_v1(payload, self.out, self.agent.buffer, self.log))
            saved = state["sources"]
            names = [source_key(n) for n in self.sources]
            if sorted(saved) != sorted(names):
                if len(saved) != 1 or len(names) != 1:
                    raise SessionError(f"{path}: written for sources {sorted(saved)}, this run "
                                       f"has {sorted(names)}")
                self.log.info(f"{path}: source {next(iter(saved))} continues as {names[0]}")
                saved = {names[0]: next(iter(saved.values()))}
            self.agent.load_state_dict(payload["agent"])
            for name, src in self.sources.items():
                s = saved[source_key(name)]
                src.episode_plan.load_state_dict(s)
                src.state.ingested = int(s["ingested"])
            self.weights_version = int(state.get("weights_version", 0))
            self.best_eval = float(state.get("best_eval", float("-inf")))
            self.last_eval = tuple(state["last_eval"]) if state.get("last_eval") else None
            self.owed = int(state.get("owed", 0))
            self.forgiven = int(state.get("forgiven", 0))
            self._forgive_over_cap()
            wall_s = float(state.get("wall_s", 0.0))
            keep = (int(state["episodes"]), int(state["evals"]))
        except SessionError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError, AttributeError,
                IndexError) as exc:
            text = str(exc).strip().splitlines()
            raise SessionError(f"{path}: not a checkpoint of this run ({type(exc).__name__}: "
                               f"{text[0] if text else ''})") from None
        sch = self.agent.schedule
        self.log.info(f"resumed from {path}: episode {sch.episode}, {self.agent.env_steps} env "
                      f"steps, buffer {len(self.agent.buffer)}, stage {sch.stage}, H "
                      f"{sch.horizon}, wall {wall_s:.0f} s")
        return wall_s, keep

