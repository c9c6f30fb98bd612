"""In-process GT-Mb-Mf training loop (no ROS): the reference the 3-node graph must match.

    python -m gtmbmf_ros.core.trainer --config config/pendulum.yaml [--set horizon=3 ...]

Writes ``out_dir/episodes.csv``, ``evals.csv``, ``curve.png`` and ``checkpoint.pt``.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from .agent import Agent
from .checkpoint import load_checkpoint, save_checkpoint
from .config import Config, load_config, to_dict
from .device import resolve_device
from .episodes import EVAL_SEED_OFFSET
from .results import CsvLog, plot_learning_curve
from .seeding import seed_everything

EPISODE_FIELDS = ["episode", "env_steps", "return", "length", "stage", "horizon", "wall_s",
                  "source"]
EVAL_FIELDS = ["episode", "env_steps", "eval_return", "eval_std", "stage", "horizon", "source"]


def run_logs(out: Path, episodes_done: int | None) -> tuple[CsvLog, CsvLog]:
    """episodes.csv and evals.csv, cut back to a checkpoint taken after ``episodes_done``
    episodes (None: no resume). episodes.csv rows are 0-based episode indices (rows 0..E-1
    belong to the checkpoint); an evals.csv row is the episode count at which it was taken."""
    keep_ep = None if episodes_done is None else episodes_done - 1
    return (CsvLog(out / "episodes.csv", EPISODE_FIELDS, keep_ep),
            CsvLog(out / "evals.csv", EVAL_FIELDS, episodes_done))


def env_spaces(env) -> tuple[int, int, np.ndarray, np.ndarray]:
    return (env.observation_space.shape[0], env.action_space.shape[0],
            env.action_space.low.astype(np.float32), env.action_space.high.astype(np.float32))


def episode_returns(policy: Callable[[np.ndarray], np.ndarray], env, episodes: int,
                    seed: int) -> list[float]:
    """Returns of ``episodes`` episodes of ``policy``, reset with seeds ``seed + i``."""
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        done, total = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(policy(obs))
            total += float(r)
            done = term or trunc
        returns.append(total)
    return returns


def evaluate(policy: Callable[[np.ndarray], np.ndarray], env, episodes: int,
             seed: int) -> tuple[float, float]:
    """Mean and std of deterministic returns over ``episodes`` seeded resets."""
    returns = episode_returns(policy, env, episodes, seed)
    return float(np.mean(returns)), float(np.std(returns))


@dataclass
class Progress:
    episode: int = 0
    env_steps: int = 0
    evals: int = 0
    best_eval: float = float("-inf")


class Trainer:
    """Runs episodes, evaluations, logs and checkpoints around one :class:`Agent`."""

    def __init__(self, cfg: Config, out_dir: str | Path | None = None,
                 prefill: list[str] | None = None, quiet: bool = False) -> None:
        from ..envs import make_env  # registers our MuJoCo pendulum

        self.cfg, tc = cfg, cfg.trainer
        self.out = Path(out_dir or tc.out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        seed_everything(tc.seed, tc.threads)
        self.env = make_env(tc.env_id, seed=tc.seed)
        self.eval_env = make_env(tc.env_id, seed=tc.seed + EVAL_SEED_OFFSET)
        self.agent = Agent(*env_spaces(self.env), cfg, seed=tc.seed)
        self.progress = Progress()
        self.quiet = quiet
        self.ckpt_path = self.out / "checkpoint.pt"
        keep = None
        if tc.resume and self.ckpt_path.exists():
            payload = load_checkpoint(self.ckpt_path)
            self.agent.load_state_dict(payload["agent"])
            self.progress = Progress(**payload["progress"])
            keep = self.progress.episode
        elif prefill:
            from ..bags.replay import prefill_buffer
            prefill_buffer(self.agent.buffer, prefill)
        self.episodes, self.evals = run_logs(self.out, keep)
        (self.out / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))

    def run_episode(self) -> tuple[float, int]:
        """One training episode; every env step is followed by one update() (lockstep)."""
        agent, p = self.agent, self.progress
        obs, _ = self.env.reset(seed=self.cfg.trainer.seed + p.episode)
        done, total, length = False, 0.0, 0
        while not done:
            action = agent.act(obs, explore=True)
            next_obs, r, term, trunc, _ = self.env.step(action)
            agent.observe(obs, action, float(r), next_obs, bool(term), bool(trunc))
            agent.update()
            obs, total, length = next_obs, total + float(r), length + 1
            p.env_steps += 1
            done = term or trunc or p.env_steps >= self.cfg.trainer.total_steps
        return total, length

    def run_eval(self) -> float:
        tc, p, sch = self.cfg.trainer, self.progress, self.agent.schedule
        mean, std = evaluate(lambda o: self.agent.act(o, explore=False), self.eval_env,
                             tc.eval_episodes, tc.seed + EVAL_SEED_OFFSET)
        self.evals.write({"episode": p.episode, "env_steps": p.env_steps, "eval_return": mean,
                          "eval_std": std, "stage": sch.stage, "horizon": sch.horizon})
        p.evals += 1
        p.best_eval = max(p.best_eval, mean)
        return mean

    def checkpoint(self) -> None:
        save_checkpoint(self.ckpt_path, {"agent": self.agent.state_dict(),
                                         "progress": vars(self.progress).copy(),
                                         "config": to_dict(self.cfg)})

    def train(self) -> Progress:
        tc, p, sch = self.cfg.trainer, self.progress, self.agent.schedule
        from tqdm import tqdm

        bar = tqdm(total=tc.total_steps, initial=p.env_steps, disable=self.quiet,
                   unit="step", dynamic_ncols=True, file=sys.stdout)
        t0 = time.perf_counter()
        if tc.eval_every and p.evals == 0:
            self.run_eval()
        while p.env_steps < tc.total_steps:
            before = p.env_steps
            ret, length = self.run_episode()
            self.episodes.write({"episode": p.episode, "env_steps": p.env_steps, "return": ret,
                                 "length": length, "stage": sch.stage, "horizon": sch.horizon,
                                 "wall_s": round(time.perf_counter() - t0, 3)})
            self.agent.end_episode()
            p.episode += 1
            line = f"ep {p.episode} return {ret:8.1f} stage {sch.stage} H {sch.horizon}"
            if tc.eval_every and p.episode % tc.eval_every == 0:
                line += f" eval {self.run_eval():8.1f}"
            bar.update(p.env_steps - before)
            bar.set_postfix_str(line)
            if tc.checkpoint_every and p.episode % tc.checkpoint_every == 0:
                self.checkpoint()
        bar.close()
        if tc.checkpoint_every:
            self.checkpoint()
        plot_learning_curve(self.out / "episodes.csv", self.out / "evals.csv",
                            self.out / "curve.png", config=self.cfg)
        return p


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
    ap.add_argument("--prefill", action="append", default=[], metavar="BAG_DIR",
                    help="pre-fill the replay buffer from recorded bag folders")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    try:
        overrides = parse_overrides(args.set)
        if args.resume:
            overrides["resume"] = True
        cfg = load_config(args.config, overrides)
    except ValueError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return 2
    try:
        resolve_device(cfg.trainer.device)   # a missing GPU is refused before anything is written
        trainer = Trainer(cfg, args.out, args.prefill, args.quiet)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    p = trainer.train()
    print(f"done: {p.episode} episodes, {p.env_steps} env steps, best eval {p.best_eval:.1f}; "
          f"outputs in {trainer.out}/ (episodes.csv, evals.csv, curve.png, checkpoint.pt)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
