"""Issue-17 item 6 probe: how well has the world model fitted its data when imitation begins?

    .venv/bin/python bench/model_fit.py [--config config/pendulum_sac.yaml] [--seeds 0,1,2]
        [--model-updates 1,4,8] [--extra 400,1600] [--set FIELD=VALUE ...]

For each seed and each ``model_updates_per_step`` value, the agent runs its config's stage 1
on the task (random steps, then the learner; the trainer's loop without evaluation) and stops
where stage 2 begins: the model the first imitation episode plans with. It is then judged on
held-out transitions of the same task (4 episodes of uniformly random actions from reset
seeds no run uses):

* ``dyn`` / ``rew``: one-step MSE of the normalised state delta and reward, the units the
  model is trained in (1.0 = predicting the mean; the unexplained share of the variance);
* ``obs@H``: the RMS error of the state after ``--horizon`` open-loop model steps along the
  held-out actions, in observation units, over every start of a held-out episode.

``--extra N,...``: then the same model keeps training on the same buffer (``model_step`` on
fresh minibatches, nothing else changes) and is judged again after N more steps in all: how
far the data would let it go. Nothing is timed; the output depends on the config and seeds.
"""
from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np
import torch
import yaml
import torch.nn.functional as F

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gtmbmf_ros.core.agent import Agent  # noqa: E402
from gtmbmf_ros.core.config import Config, load_config  # noqa: E402
from gtmbmf_ros.core.model_learning import model_step, refresh_normalizers  # noqa: E402
from gtmbmf_ros.core.schedule import PRETRAIN  # noqa: E402
from gtmbmf_ros.core.trainer import env_spaces  # noqa: E402
from gtmbmf_ros.envs import make_env  # noqa: E402

HELD_OUT_SEED = 900_000     # reset seeds of the held-out episodes: no run or eval uses them
HELD_OUT_EPISODES = 4


def after_stage1(cfg: Config, seed: int) -> Agent:
    """The agent where its stage 2 begins, trained as the trainer trains it (no evaluation)."""
    env = make_env(cfg.trainer.env_id, seed=seed)
    agent = Agent(*env_spaces(env), cfg, seed=seed)
    obs, _ = env.reset(seed=seed)
    while agent.schedule.stage == PRETRAIN:
        action = agent.act(obs, explore=True)
        nxt, r, term, trunc, _ = env.step(action)
        agent.observe(obs, action, float(r), nxt, bool(term), bool(trunc))
        agent.update()
        obs = nxt
        if term or trunc:
            agent.end_episode()
            obs, _ = env.reset(seed=seed + agent.schedule.episode)
    agent.close()
    return agent


def held_out(cfg: Config) -> list[dict[str, torch.Tensor]]:
    """Episodes of uniformly random actions: obs [T, S], action [T, A], reward, next_obs."""
    env = make_env(cfg.trainer.env_id, seed=HELD_OUT_SEED)
    rng = np.random.default_rng(HELD_OUT_SEED)
    low, high = env.action_space.low, env.action_space.high
    episodes = []
    for i in range(HELD_OUT_EPISODES):
        obs, _ = env.reset(seed=HELD_OUT_SEED + i)
        rows: dict[str, list] = {"obs": [], "action": [], "reward": [], "next_obs": []}
        while True:
            action = rng.uniform(low, high).astype(np.float32)
            nxt, r, term, trunc, _ = env.step(action)
            for key, value in (("obs", obs), ("action", action), ("reward", r), ("next_obs", nxt)):
                rows[key].append(value)
            obs = nxt
            if term or trunc:
                break
        episodes.append({k: torch.as_tensor(np.array(v), dtype=torch.float32)
                         for k, v in rows.items()})
    return episodes


@torch.no_grad()
def judge(agent: Agent, episodes: list[dict[str, torch.Tensor]], horizon: int) -> dict[str, float]:
    m = agent.model
    obs, act, rew, nxt = (torch.cat([e[k] for e in episodes])
                          for k in ("obs", "action", "reward", "next_obs"))
    x = m.features(obs, act)
    out = {"dyn": F.mse_loss(m.dynamics(x), m.delta_norm(nxt - obs)).item(),
           "rew": F.mse_loss(m.reward(x), m.reward_norm(rew.unsqueeze(-1))).item()}
    errors = []
    for e in episodes:      # every start with H steps after it, rolled out together
        starts = len(e["obs"]) - horizon + 1
        s = e["obs"][:starts]
        for t in range(horizon):
            s = m.next_obs(s, e["action"][t:t + starts])
        errors.append((s - e["next_obs"][horizon - 1:horizon - 1 + starts]).pow(2).sum(-1))
    out[f"obs@{horizon}"] = torch.cat(errors).mean().sqrt().item()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "pendulum_sac.yaml"))
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--model-updates", default="1,4,8", help="model_updates_per_step values")
    ap.add_argument("--extra", default="", help="more model steps on the same buffer, N,...")
    ap.add_argument("--horizon", type=int, default=10, help="open-loop steps for obs@H")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    args = ap.parse_args()
    torch.set_num_threads(1)
    seeds = [int(s) for s in args.seeds.split(",")]
    extra = sorted(int(n) for n in args.extra.split(",") if n)
    base = load_config(args.config)
    episodes = held_out(base)
    print(f"{args.config}, held-out: {HELD_OUT_EPISODES} random-action episodes; "
          f"dyn / rew: normalised one-step MSE, obs@{args.horizon}: RMS state error after "
          f"{args.horizon} open-loop steps")
    print(f"| model updates / env step | updates before imitation | more steps | "
          f"dyn | rew | obs@{args.horizon} |")
    print("|---|---|---|---|---|---|")
    for m_updates in (int(v) for v in args.model_updates.split(",")):
        table: dict[int, list[dict[str, float]]] = {}
        counts = []
        for seed in seeds:
            cfg = load_config(args.config)
            for item in args.set:
                field, _, value = item.partition("=")
                cfg.set_flat(field.strip(), yaml.safe_load(value))
            cfg.set_flat("model_updates_per_step", m_updates)
            agent = after_stage1(cfg, seed)
            counts.append(max(0, agent.env_steps - cfg.learn.learning_starts + 1) * m_updates)
            refresh_normalizers(agent.model, agent.buffer)
            table.setdefault(0, []).append(judge(agent, episodes, args.horizon))
            done = 0
            for n in extra:
                for _ in range(n - done):
                    model_step(agent.model, agent.opt_model,
                               agent.buffer.sample(cfg.learn.batch_size, agent.rng))
                done = n
                table.setdefault(n, []).append(judge(agent, episodes, args.horizon))
        for n, rows in table.items():
            cells = [statistics.median(r[k] for r in rows) for k in rows[0]]
            spread = [(min(r[k] for r in rows), max(r[k] for r in rows)) for k in rows[0]]
            text = " | ".join(f"{c:.4f} [{lo:.4f}, {hi:.4f}]" for c, (lo, hi) in zip(cells, spread))
            print(f"| {m_updates} | {statistics.median(counts):.0f} | {n} | {text} |")


if __name__ == "__main__":
    main()
