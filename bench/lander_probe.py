"""Issue-17 item 1 probe: are the planner's imitation labels good actions on the true lander?

    .venv/bin/python bench/lander_probe.py CKPT [CKPT ...] [--states 48] [--horizons 5,3,1]
        [--reps 2] [--tail 400] [--json out.json]

LunarLander's Box2D world cannot be copied, but it is deterministic given the reset seed and
the actions taken (the engines' dispersion comes from the env's seeded generator), so a state
is reproduced by replaying its episode's actions from the reset. Probe states: ``--states``
episodes of the checkpoint's own actor with its exploration noise (reset seeds 50,000 + i),
one state each at a uniformly drawn step before the episode ends.

From each state, the truth of an action sequence is its discounted return in the real env:
the sequence open loop, then the checkpoint's deterministic actor mu for up to ``--tail``
steps (until the episode ends; gamma^400 ~ 0.02). Per planner horizon H (the checkpoint's
planner settings, ``--reps`` planner seeds):

* the label's true advantage over mu: Q^mu(s, label) - Q^mu(s, mu(s)) (mean, median, the
  share of states where it is worse than mu by more than 1), |label - mu(s)|;
* the planner's optimism: the model's score of the sequence it chose (sum of predicted
  rewards + gamma^H V(s_H)) minus that sequence's true return, next to the same for sample 0
  of the K (mu's own rollout in the model, unperturbed): the part of the chosen sequence's
  margin over mu's that the real lander does not pay;
* the world model's open-loop error along mu's sequence: mean |predicted - true| of the
  state after H steps over its six kinematic coordinates (the leg contacts left out), each
  relative to its spread over the probe states.

One line per checkpoint before the table: env steps, stage, live H.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gtmbmf_ros.core.agent import Agent  # noqa: E402
from gtmbmf_ros.core.checkpoint import load_checkpoint  # noqa: E402
from gtmbmf_ros.core.config import from_dict  # noqa: E402
from gtmbmf_ros.core.networks import SoftStateValue  # noqa: E402
from gtmbmf_ros.core.planner import PlannerSettings, plan  # noqa: E402
from gtmbmf_ros.core.trainer import env_spaces  # noqa: E402
from gtmbmf_ros.envs import make_env  # noqa: E402

SEED0 = 50_000
KINEMATIC = 6       # x, y, vx, vy, angle, angular velocity; the two leg contacts are 0/1


def load_agent(path: str) -> Agent:
    payload = load_checkpoint(Path(path))
    cfg = from_dict(payload["config"])
    if "LunarLander" not in cfg.trainer.env_id:
        raise SystemExit(f"{path}: a LunarLander checkpoint is needed, not {cfg.trainer.env_id}")
    env = make_env(cfg.trainer.env_id, seed=0)
    agent = Agent(*env_spaces(env), cfg, seed=cfg.trainer.seed, device="cpu")
    agent.load_state_dict(payload["agent"])
    return agent


def mu(agent: Agent, obs: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return agent.act(np.asarray(obs, np.float32), explore=False)


class Replayer:
    """Reproduces a state by replaying its episode's actions from the reset."""

    def __init__(self, env_id: str) -> None:
        self.env = make_env(env_id)

    def at(self, seed: int, prefix: list[np.ndarray]):
        obs, _ = self.env.reset(seed=seed)
        for a in prefix:
            obs, _, term, trunc, _ = self.env.step(a)
            assert not (term or trunc), "a probe state's prefix ended its episode"
        return obs

    def true_return(self, agent: Agent, seed: int, prefix, first: np.ndarray, tail: int,
                    gamma: float) -> tuple[float, np.ndarray | None]:
        """Discounted return of ``first`` (an [H, A] sequence, open loop) then mu; and the
        observation after the sequence (None if the episode ended within it)."""
        obs = self.at(seed, prefix)
        ret, disc, after = 0.0, 1.0, None
        done = False
        for a in first:
            obs, r, term, trunc, _ = self.env.step(np.asarray(a, np.float32))
            ret += disc * r
            disc *= gamma
            if term or trunc:
                done = True
                break
        if not done:
            after = np.asarray(obs, np.float32)
            for _ in range(tail):
                obs, r, term, trunc, _ = self.env.step(mu(agent, obs))
                ret += disc * r
                disc *= gamma
                if term or trunc:
                    break
        return ret, after


def probe_states(agent: Agent, rep: Replayer, n: int):
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        seed = SEED0 + i
        obs, _ = rep.env.reset(seed=seed)
        actions, seen = [], []
        while True:
            a = agent.act(np.asarray(obs, np.float32), explore=True)
            seen.append(np.array(obs, copy=True))
            actions.append(a)
            obs, _, term, trunc, _ = rep.env.step(a)
            if term or trunc:
                break
        t = int(rng.integers(0, len(actions)))      # the state before action t: not terminal
        # the premise of the probe: a replay reaches the very state the episode was in
        if not np.array_equal(rep.at(seed, actions[:t]), seen[t]):
            raise SystemExit(f"reset seed {seed}: replaying {t} actions did not reproduce the "
                             "episode's state; the env is not deterministic given its actions")
        out.append((seed, actions[:t]))
    return out


def probe(path: str, n: int, horizons: list[int], reps: int, tail: int) -> dict:
    agent = load_agent(path)
    cfg, gamma = agent.cfg, agent.cfg.learn.gamma
    rep = Replayer(cfg.trainer.env_id)
    starts = probe_states(agent, rep, n)
    s = torch.as_tensor(np.stack([rep.at(seed, pre) for seed, pre in starts]), dtype=torch.float32)
    spread = s.std(0).clamp_min(1e-3)
    with torch.no_grad():
        m = agent.actor(s)          # SAC: its deterministic (mean) action
    q_mu = [rep.true_return(agent, seed, pre, m[i:i + 1].numpy(), tail, gamma)[0]
            for i, (seed, pre) in enumerate(starts)]
    q_mu = np.array(q_mu)
    head = (f"{path}: {agent.env_steps} env steps, stage {agent.schedule.stage}, live H "
            f"{agent.schedule.horizon}; {n} states, true Q^mu(s, mu(s)) mean {q_mu.mean():.1f}")
    print("\n" + head)
    print("| H | label adv mean | median | worse than mu | abs(label - mu) | optimism, chosen "
          "| optimism, mu's sequence | model error after H (x spread) |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    value = SoftStateValue(agent.actor, agent.critic_t, agent.alpha) if agent.sac else None
    for h in horizons:
        st = PlannerSettings.from_config(cfg, h, agent.low, agent.high)
        st = type(st)(**{**st.__dict__, "keep_samples": True})
        adv, dist, opt_best, opt_mu, err = [], [], [], [], []
        for r in range(reps):
            out = plan(s, st, agent.model, agent.actor, agent.actor_t, agent.critic_t,
                       torch.Generator().manual_seed(r), value=value)
            best = out.scores.argmax(1)
            for i, (seed, pre) in enumerate(starts):
                chosen = out.sequences[i, best[i]].numpy()
                own = out.sequences[i, 0].numpy()
                q_lab, _ = rep.true_return(agent, seed, pre, chosen[:1], tail, gamma)
                adv.append(q_lab - q_mu[i])
                dist.append(float(np.abs(chosen[0] - m[i].numpy()).mean()))
                g_best, _ = rep.true_return(agent, seed, pre, chosen, tail, gamma)
                g_own, after = rep.true_return(agent, seed, pre, own, tail, gamma)
                opt_best.append(float(out.scores[i, best[i]]) - g_best)
                opt_mu.append(float(out.scores[i, 0]) - g_own)
                if r == 0 and after is not None:
                    x = s[i:i + 1]
                    with torch.no_grad():
                        for a in out.sequences[i:i + 1, 0].unbind(1):
                            x = agent.model.next_obs(x, a)
                    gap = (x[0] - torch.as_tensor(after)).abs() / spread
                    err.append(float(gap[:KINEMATIC].mean()))
        adv = np.array(adv)
        row = {"horizon": h, "adv_mean": float(adv.mean()), "adv_median": float(np.median(adv)),
               "worse": float((adv < -1.0).mean()), "dist": float(np.mean(dist)),
               "optimism_chosen": float(np.mean(opt_best)), "optimism_mu": float(np.mean(opt_mu)),
               "model_error": float(np.mean(err)) if err else float("nan")}
        rows.append(row)
        print(f"| {h} | {row['adv_mean']:+.2f} | {row['adv_median']:+.2f} | {row['worse']:.0%} | "
              f"{row['dist']:.2f} | {row['optimism_chosen']:+.1f} | {row['optimism_mu']:+.1f} | "
              f"{row['model_error']:.2f} |")
    return {"checkpoint": path, "env_steps": agent.env_steps, "stage": agent.schedule.stage,
            "q_mu_mean": float(q_mu.mean()), "rows": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--states", type=int, default=48)
    ap.add_argument("--horizons", default="5,3,1")
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--tail", type=int, default=400)
    ap.add_argument("--json")
    a = ap.parse_args()
    torch.set_num_threads(1)
    hs = [int(h) for h in a.horizons.split(",")]
    res = [probe(p, a.states, hs, a.reps, a.tail) for p in a.checkpoints]
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
