"""In-process GT-Mb-Mf training (no ROS): one env feeding a learning session.

    python -m gtmbmf_ros.core.trainer --config config/pendulum.yaml [--set horizon=3 ...]

The session (``core/session.py``) does everything but stepping the env: the same object the
learner node drives, so both write the same ``episodes.csv``, ``evals.csv``, ``curve.png`` and
``checkpoint.pt`` into ``out_dir``, and either resumes the other's checkpoint. The episode
order (evaluation block first, reset seeds, the last episode cut at ``total_steps``) is the
session's EpisodePlan, the one the ROS sim follows. SIGINT or SIGTERM stops at the next step
with a final checkpoint; ``--set resume=true`` continues the run.
"""
from __future__ import annotations

import argparse
import signal
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from .config import Config, load_config
from .device import resolve_device
from .episodes import EVAL_SEED_OFFSET, Episode
from .seeding import seed_everything
from .session import (DEFAULT_SOURCE, Due, PrintLog, Session, SessionError, Transition,
                      env_spaces)


def episode_returns(policy: Callable[[np.ndarray], np.ndarray], env, episodes: int,
                    seed: int, on_reset: Callable[[], None] | None = None) -> list[float]:
    """Returns of ``episodes`` episodes of ``policy``, reset with seeds ``seed + i``;
    ``on_reset`` (e.g. ``Agent.start_episode``) is called after every reset."""
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        if on_reset is not None:
            on_reset()
        done, total = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(policy(obs))
            total += float(r)
            done = term or trunc
        returns.append(total)
    return returns


def evaluate(policy: Callable[[np.ndarray], np.ndarray], env, episodes: int,
             seed: int, on_reset: Callable[[], None] | None = None) -> tuple[float, float]:
    """Mean and std of deterministic returns over ``episodes`` seeded resets."""
    returns = episode_returns(policy, env, episodes, seed, on_reset)
    return float(np.mean(returns)), float(np.std(returns))


@dataclass
class Progress:
    episode: int = 0
    env_steps: int = 0
    evals: int = 0
    best_eval: float = float("-inf")
    stopped: bool = False       # stopped early (a signal), not at total_steps
    checkpoint_failed: bool = False     # the final checkpoint could not be written


class Trainer:
    """Runs the session's episodes on a local env (training and evaluation copies)."""

    def __init__(self, cfg: Config, out_dir: str | Path | None = None,
                 prefill: list[str] | None = None, quiet: bool = False) -> None:
        from ..envs import make_env  # registers our MuJoCo pendulum

        self.cfg, tc = cfg, cfg.trainer
        self.out = Path(out_dir or tc.out_dir)
        self.quiet = quiet
        self._bar = None
        self._line = ""
        seed_everything(tc.seed, tc.threads)
        self.env = make_env(tc.env_id, seed=tc.seed)
        self.eval_env = make_env(tc.env_id, seed=tc.seed + EVAL_SEED_OFFSET)
        self.session = Session(cfg, env_spaces(self.env), out_dir=self.out,
                               prefill=prefill or (), log=PrintLog(quiet, self._write),
                               save_config=True)
        self.agent = self.session.agent

    def _write(self, line: str) -> None:
        if self._bar is not None:
            self._bar.write(line)
        else:
            print(line, flush=True)

    def run_episode(self, ep: Episode, stop: Callable[[], bool]) -> bool:
        """One episode of the plan, every step fed to the session (training steps: one
        update each, lockstep). False if ``stop`` cut it short."""
        s, agent = self.session, self.agent
        env = self.eval_env if ep.eval else self.env
        left = s.episode_plan().steps_left()
        obs, _ = env.reset(seed=ep.seed)
        agent.start_episode()
        step, done = 0, False
        while not done:
            action = agent.act(obs, explore=not ep.eval)
            next_obs, r, term, trunc, _ = env.step(action)
            step += 1
            if not ep.eval and step >= left:
                trunc = True               # the run's budget ends this episode
            self.handle(s.ingest(DEFAULT_SOURCE, Transition(
                obs, action, float(r), next_obs, bool(term), bool(trunc), ep.index, step - 1,
                ep.eval)))
            obs, done = next_obs, bool(term or trunc)
            if stop():
                return done
        return True

    def handle(self, due: Due) -> None:
        if due.checkpoint is not None:
            self.session.save(due.checkpoint)
        bar = self._bar
        if bar is None:
            return
        if due.progress is not None:
            bar.update(due.progress.train_steps - bar.n)
        if due.episode:
            e = due.episode
            self._line = (f"ep {e['episode']} return {e['return']:8.1f} stage {e['stage']} "
                          f"H {e['horizon']}")
        if due.episode or due.evaluation:
            ev = due.evaluation
            bar.set_postfix_str(self._line + (f" eval {ev['eval_return']:8.1f}" if ev else ""))

    def train(self, stop: Callable[[], bool] | None = None) -> Progress:
        """Run to ``total_steps`` (or until ``stop()`` is true: a final checkpoint holds the
        episodes finished so far)."""
        from tqdm import tqdm

        s, tc, stop = self.session, self.cfg.trainer, stop or (lambda: False)
        self._bar = tqdm(total=tc.total_steps, initial=s.episode_plan().train_steps,
                         disable=self.quiet, unit="step", dynamic_ncols=True, file=sys.stdout)
        stopped = False
        try:
            while (ep := s.episode_plan().next()) is not None:
                if stop() or not self.run_episode(ep, stop) or stop():
                    stopped = True
                    break
        finally:
            self._bar.close()
            self._bar = None
        try:
            failed = bool(tc.checkpoint_every) and not s.save(s.snapshot(), final=True)
        finally:
            s.close()
        s.plot()
        return Progress(self.agent.schedule.episode, self.agent.env_steps, s.evals.rows,
                        s.best_eval, stopped, failed)


def parse_overrides(items: list[str]) -> dict:
    """``name=value`` pairs, values parsed as YAML scalars (3, 1e-3, true, [64, 64])."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--set expects name=value, got {item!r}")
        out[name.strip()] = yaml.safe_load(value)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="GT-Mb-Mf in-process trainer (no ROS)")
    ap.add_argument("--config", help="YAML config (default: built-in defaults)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override one field, e.g. --set horizon=3 (repeatable)")
    ap.add_argument("--out", help="run directory (overrides trainer.out_dir)")
    ap.add_argument("--resume", action="store_true", help="continue from out/checkpoint.pt")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace a previous run in the run directory")
    ap.add_argument("--prefill", action="append", default=[], metavar="BAG_DIR",
                    help="pre-fill the replay buffer from recorded bag folders")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    # a signal only asks to stop: the loop ends after the step in progress, never inside an
    # update or a checkpoint write, and the final checkpoint is written. Installed before the
    # session opens the run directory (a resume trims its CSVs there), so a signal while it
    # does is honoured the same way. The handler only appends (no lock: a second Ctrl-C
    # interrupting the first handler cannot deadlock).
    got: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda n, _f: got.append(n))
    try:
        overrides = parse_overrides(args.set)
        for flag in ("resume", "overwrite"):
            if getattr(args, flag):
                overrides[flag] = True
        cfg = load_config(args.config, overrides)
    except ValueError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return 2
    try:
        resolve_device(cfg.trainer.device)   # a missing GPU is refused before anything is written
        trainer = Trainer(cfg, args.out, args.prefill, args.quiet)
    except (SessionError, ValueError) as exc:
        print(f"trainer: refusing to start: {exc}", file=sys.stderr)
        return 2
    p = trainer.train(lambda: bool(got))
    outputs = [n for n in ("episodes.csv", "evals.csv", "curve.png", "checkpoint.pt")
               if (trainer.out / n).exists()]
    if p.checkpoint_failed:     # the error line above says why; a caller must not read success
        print(f"final checkpoint NOT written after {p.episode} episodes, {p.env_steps} env "
              f"steps; outputs in {trainer.out}/ ({', '.join(outputs)})", file=sys.stderr)
        return 1
    if p.stopped:
        sig = signal.Signals(got[0] if got else signal.SIGINT)
        print(f"stopped by {sig.name} after {p.episode} episodes, {p.env_steps} env steps; "
              f"outputs in {trainer.out}/ ({', '.join(outputs)}); continue with --resume")
        return 128 + int(sig)
    print(f"done: {p.episode} episodes, {p.env_steps} env steps, best eval {p.best_eval:.1f}; "
          f"outputs in {trainer.out}/ ({', '.join(outputs)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
