"""Off-robot evaluation: deterministic episodes of received actor weights on a simulated copy
of the task, without ROS.

On a robot running in real time an evaluation episode costs robot time that no training
transition comes from. The ``evaluator`` node instead takes snapshots of the ``actor_weights``
stream, each stamped with what was known when it arrived (the robot's training transitions,
the learner's counts), and evaluates them here, on its own environment: ``episodes``
deterministic episodes reset with ``seed + EVAL_SEED_OFFSET + i``, the in-process trainer's
and the sim's evaluation protocol (``core/episodes.py``), so a snapshot scores what the
trainer's evaluation of the same actor scores.

Which snapshots: the first weights, then whichever arrive once ``period_s`` seconds, or
``every_versions`` versions, or ``every_steps`` robot training transitions have passed since
the last snapshot. Snapshots wait in a FIFO of ``queue_size``: 1 keeps only the newest (a
live monitor that never lags), more keeps a robot-time grid that a slow evaluator still
completes later (a benchmark; the stamps, not the evaluation time, say when the weights
existed). When the FIFO is full the oldest waiting snapshot is dropped and counted.
"""
from __future__ import annotations

import csv
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .episodes import EVAL_SEED_OFFSET
from .policy import RemotePolicy
from .results import CsvLog, data_rows
from .run_dir import SessionError
from .trainer import episode_returns

CSV_NAME = "evals_offline.csv"
FIELDS = ["eval", "episode", "env_steps", "robot_steps", "weights_version", "stage",
          "horizon", "eval_return", "eval_std", "episodes", "wall_s", "eval_s"]
UNKNOWN = -1


@dataclass
class Snapshot:
    """One received actor, stamped at arrival (UNKNOWN = -1 where nothing was reported)."""

    version: int
    meta: dict[str, Any]
    state: dict[str, np.ndarray]
    robot_steps: int = UNKNOWN   # training transitions the robot had sent (counted here)
    env_steps: int = UNKNOWN     # training transitions the learner had ingested
    episode: int = UNKNOWN       # training episodes the learner had finished
    stage: int = UNKNOWN
    horizon: int = UNKNOWN
    wall_s: float = 0.0          # seconds since the evaluator started


@dataclass
class EvalResult:
    snapshot: Snapshot
    index: int
    returns: list[float]
    eval_s: float

    @property
    def mean(self) -> float:
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        return float(np.std(self.returns))

    def row(self) -> dict[str, Any]:
        s = self.snapshot
        return {"eval": self.index, "episode": s.episode, "env_steps": s.env_steps,
                "robot_steps": s.robot_steps, "weights_version": s.version,
                "stage": s.stage, "horizon": s.horizon, "eval_return": self.mean,
                "eval_std": self.std, "episodes": len(self.returns),
                "wall_s": round(s.wall_s, 3), "eval_s": round(self.eval_s, 4)}


@dataclass
class SnapshotTrigger:
    """Whether the newest weights become a snapshot; 0 turns a criterion off."""

    period_s: float = 0.0
    every_versions: int = 0
    every_steps: int = 0
    last: Snapshot | None = field(default=None, repr=False)
    last_at: float = field(default=0.0, repr=False)    # when ``last`` was taken

    def __post_init__(self) -> None:
        if self.period_s < 0 or self.every_versions < 0 or self.every_steps < 0:
            raise ValueError("eval_period_s, eval_every_versions and eval_every_steps must "
                             "be >= 0")
        if not (self.period_s or self.every_versions or self.every_steps):
            raise ValueError("nothing would ever be evaluated: set eval_period_s, "
                             "eval_every_versions or eval_every_steps above 0")

    def due(self, snap: Snapshot, now: float) -> bool:
        last = self.last
        if last is None or snap.version < last.version:   # first weights, or a new learner
            return True
        if snap.version == last.version:
            return False
        return bool((self.period_s and now - self.last_at >= self.period_s)
                    or (self.every_versions
                        and snap.version - last.version >= self.every_versions)
                    or (self.every_steps and last.robot_steps >= 0
                        and snap.robot_steps - last.robot_steps >= self.every_steps))

    def taken(self, snap: Snapshot, now: float) -> None:
        self.last, self.last_at = snap, now


class OfflineEvaluator:
    """Deterministic episodes of an actor given as actor_weights contents, on a local env."""

    def __init__(self, env_id: str, seed: int, episodes: int) -> None:
        from ..envs import make_env

        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        self.seed, self.episodes = int(seed), int(episodes)
        # the same env object and reset seeds as Trainer.eval_env / the sim's eval env
        self.env = make_env(env_id, seed=self.seed + EVAL_SEED_OFFSET)
        space = self.env.action_space
        self.obs_dim = int(self.env.observation_space.shape[0])
        self.policy = RemotePolicy(space.low, space.high)

    def returns(self, version: int, meta: Mapping[str, Any],
                state: Mapping[str, np.ndarray]) -> list[float]:
        """Returns of the evaluation episodes; ValueError/RuntimeError/KeyError if the weights
        do not fit this task (wrong sizes, missing meta, foreign tensor names)."""
        if int(meta["obs_dim"]) != self.obs_dim:
            raise ValueError(f"actor for {meta['obs_dim']} observations, env has "
                             f"{self.obs_dim}")
        self.policy.load(version, meta, state)
        return episode_returns(lambda o: self.policy.act(o, explore=False), self.env,
                               self.episodes, self.seed + EVAL_SEED_OFFSET)

    def close(self) -> None:
        self.env.close()


def open_offline_log(out: Path, resume: bool, overwrite: bool) -> CsvLog:
    """``out/evals_offline.csv`` under the run-directory rule (``core/run_dir.py``): earlier
    evaluations are continued (``resume``: every complete row kept) or replaced
    (``overwrite``), never emptied silently; a file of other columns is not continued.
    Raises SessionError, one line naming the file."""
    path = out / CSV_NAME
    if out.exists() and not out.is_dir():
        raise SessionError(f"out_dir {out} is a file, not a directory")
    if resume and overwrite:
        raise SessionError(f"resume and overwrite are both set: resume continues the "
                           f"evaluations in {path}, overwrite replaces them; set one")
    if resume and path.is_file():
        with path.open() as f:
            header = next(csv.reader(f), [])
        if header and header != FIELDS:
            raise SessionError(f"{path}: written with the columns {header}, this evaluator "
                               f"writes {FIELDS}; not continued (move it away or set "
                               "overwrite: true)")
        return CsvLog(path, FIELDS, 2**62)       # a torn last line is dropped
    found = data_rows(path)
    if found and not (resume or overwrite):
        raise SessionError(f"{path} holds {found} evaluations of a previous run; set resume: "
                           "true to continue them or overwrite: true to replace them, or "
                           "choose another out_dir")
    return CsvLog(path, FIELDS)


class EvaluationRun:
    """Snapshots in, evaluations out, ``evals_offline.csv`` written: the whole evaluator node
    without ROS. Thread-safe: the node's callbacks stamp and offer weights while its worker
    thread calls :meth:`evaluate_next`."""

    def __init__(self, evaluator: OfflineEvaluator, trigger: SnapshotTrigger,
                 out_dir: str | Path | None, queue_size: int = 1, resume: bool = False,
                 clock=time.monotonic, overwrite: bool = False) -> None:
        if queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {queue_size}")
        self.evaluator, self.trigger, self.clock = evaluator, trigger, clock
        self.t0 = clock()
        self.lock = threading.Lock()
        self.queue: deque[Snapshot] = deque()
        self.queue_size = int(queue_size)
        self.latest: Snapshot | None = None
        self.counts = {"robot_steps": 0, "env_steps": UNKNOWN, "episode": UNKNOWN,
                       "stage": UNKNOWN, "horizon": UNKNOWN}
        self.weights_received = 0
        self.skipped = 0           # snapshots dropped from a full queue
        self.rejected = 0          # snapshots whose weights did not fit the task
        self.evaluations = 0
        self.last: EvalResult | None = None
        self.log = None
        if out_dir is not None:
            self.log = open_offline_log(Path(out_dir), resume, overwrite)
            self.evaluations = self.log.rows

    # -- stamps --------------------------------------------------------------------------
    def robot_step(self, n: int = 1) -> None:
        with self.lock:
            self.counts["robot_steps"] += n

    def learner_counts(self, **values: int) -> None:
        """Latest learner counts (env_steps, episode, stage, horizon), as reported."""
        with self.lock:
            for k, v in values.items():
                if k in self.counts and k != "robot_steps" and v is not None:
                    self.counts[k] = int(v)

    # -- snapshots -----------------------------------------------------------------------
    def weights(self, version: int, meta: Mapping[str, Any],
                state: Mapping[str, np.ndarray]) -> bool:
        """Weights arrived: stamp them; True if they became a snapshot to evaluate."""
        with self.lock:
            c = self.counts
            env_steps = meta.get("env_steps", c["env_steps"])   # exact if the learner sent it
            now = self.clock() - self.t0
            snap = Snapshot(int(version), dict(meta), dict(state), c["robot_steps"],
                            int(env_steps), c["episode"], c["stage"], c["horizon"], now)
            self.weights_received += 1
            self.latest = snap
            return self._offer(snap, now)

    def poll(self) -> bool:
        """The period criterion while no new weights come: the newest ones, once due."""
        with self.lock:
            snap = self.latest
            if snap is None or self.trigger.last is snap:
                return False
            return self._offer(snap, self.clock() - self.t0)

    def _offer(self, snap: Snapshot, now: float) -> bool:
        if not self.trigger.due(snap, now):
            return False
        self.trigger.taken(snap, now)
        if len(self.queue) >= self.queue_size:
            self.queue.popleft()
            self.skipped += 1
        self.queue.append(snap)
        return True

    def pending(self) -> int:
        with self.lock:
            return len(self.queue)

    # -- evaluation ----------------------------------------------------------------------
    def evaluate_next(self) -> EvalResult | None:
        """Evaluate the oldest waiting snapshot (None if none); weights that do not fit the
        task raise ValueError after being counted as rejected."""
        with self.lock:
            if not self.queue:
                return None
            snap = self.queue.popleft()
        t = time.perf_counter()
        try:
            returns = self.evaluator.returns(snap.version, snap.meta, snap.state)
        except (ValueError, RuntimeError, KeyError, TypeError) as exc:
            with self.lock:
                self.rejected += 1
            raise ValueError(f"weights version {snap.version} do not fit this task: "
                             f"{exc}") from None
        with self.lock:
            result = EvalResult(snap, self.evaluations, returns, time.perf_counter() - t)
            self.evaluations += 1
            self.last = result
        if self.log is not None:
            self.log.write(result.row())
        return result

    def status(self) -> dict[str, Any]:
        with self.lock:
            last = self.last
            return {"evaluations": self.evaluations, "pending": len(self.queue),
                    "skipped": self.skipped, "rejected": self.rejected,
                    "weights_received": self.weights_received,
                    "weights_version": self.latest.version if self.latest else UNKNOWN,
                    "evaluated_version": last.snapshot.version if last else UNKNOWN,
                    "eval_return": last.mean if last else math.nan,
                    "eval_robot_steps": last.snapshot.robot_steps if last else UNKNOWN,
                    "robot_steps": self.counts["robot_steps"],
                    "env_steps": self.counts["env_steps"]}
