"""Issue-17 item 6 probe: are the planner's imitation labels good actions in the true
pendulum, and what happens to a policy that keeps imitating them at low H?

    .venv/bin/python bench/imitation_probe.py labels CKPT [CKPT ...] [--horizons 10,5,3,2,1]
    .venv/bin/python bench/imitation_probe.py continue CKPT --steps 400 \
        --variants base,stage3,plan_every1,trust0.1,dpg [--repeats 3]
    .venv/bin/python bench/imitation_probe.py starts CKPT [CKPT ...] [--episodes 10]

The pendulum's dynamics are known in closed form (gymnasium's Pendulum-v1, which
``MujocoPendulum`` reproduces to float rounding), so both modes judge with the true
dynamics, batched, instead of the learned model:

* ``labels``: for 256 replay-buffer states of a trained agent (a run's checkpoint.pt), the
  true Q^mu(s, a) = r(s, a) + sum_t gamma^t r along the agent's own actor mu for 300 steps.
  Per planner horizon H (the checkpoint's planner settings), the label's true advantage
  A = Q^mu(s, label) - Q^mu(s, mu(s)): its mean and median, the share of states where the
  label is worse than mu(s) (A < -0.01), |label - mu(s)|, and the label's spread over 4
  planner seeds. For comparison: the best advantage on a 41-action grid, the critic's own
  argmax over that grid, and a small step along the sign of the critic's dQ/da at mu(s)
  (the direction DDPG's actor gradient takes).
* ``continue``: from the checkpoint, train ``--steps`` env steps under each variant (the
  agent's own update loop) and evaluate mu every 50 steps on 100 fixed start states:
  median and mean return and the share of starts that never swing up (return < -400).
  Variants: ``base`` (as configured), ``stage3`` (stop imitating now: plain DDPG), ``imitateHN`` (imitate at
  H N from now on, until the schedule's next reduction),
  ``plan_every1`` (one planner call per actor step, label_memory 1), ``trustD`` (labels
  clamped to mu(s) +- D x the half action range), ``dpg`` (stage 2 continues, the actor
  ascends Q instead of imitating), ``FIELD=VALUE`` (a live config change, e.g.
  ``actor_lr=0.0001``).
* ``starts``: the run's own evaluation episodes (the env, reset seeds and deterministic actor
  of the trainer's eval blocks), one row per start: the start angle and velocity, the
  return, the full turns the pendulum made and its mean |angle| over the last 50 steps. An
  eval mean that falls while most starts stay near -120 is a few starts failing; turns >= 1
  with a large final |angle| is the actor pumping the pendulum round instead of holding it.

Nothing is timed; the output depends only on the checkpoint and the seeds.
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gtmbmf_ros.core import ddpg  # noqa: E402
from gtmbmf_ros.core.agent import Agent  # noqa: E402
from gtmbmf_ros.core.checkpoint import load_checkpoint  # noqa: E402
from gtmbmf_ros.core.config import from_dict  # noqa: E402
from gtmbmf_ros.core.episodes import EVAL_SEED_OFFSET  # noqa: E402
from gtmbmf_ros.core.networks import SoftStateValue  # noqa: E402
from gtmbmf_ros.core.planner import PlannerSettings, plan  # noqa: E402
from gtmbmf_ros.core.schedule import FINETUNE, IMITATION  # noqa: E402
from gtmbmf_ros.core.trainer import env_spaces  # noqa: E402
from gtmbmf_ros.envs import make_env  # noqa: E402

GAMMA, TAIL = 0.99, 300
FAILED = -400.0     # a pendulum episode below this never swung up


def load_agent(path: str) -> Agent:
    payload = load_checkpoint(Path(path))
    cfg = from_dict(payload["config"])
    if "Pendulum" not in cfg.trainer.env_id:
        raise SystemExit(f"{path}: the probe knows the pendulum's dynamics only, not "
                         f"{cfg.trainer.env_id}")
    env = make_env(cfg.trainer.env_id, seed=0)
    agent = Agent(*env_spaces(env), cfg, seed=cfg.trainer.seed, device="cpu")
    agent.load_state_dict(payload["agent"])
    return agent


def true_step(th: torch.Tensor, thd: torch.Tensor, u: torch.Tensor):
    """Pendulum-v1: g 10, m 1, l 1, dt 0.05, torque and speed clipped; reward on the pre-step
    state."""
    u = u.clamp(-2.0, 2.0)
    cost = (((th + math.pi) % (2 * math.pi)) - math.pi) ** 2 + 0.1 * thd ** 2 + 0.001 * u ** 2
    thd = (thd + (15.0 * torch.sin(th) + 3.0 * u) * 0.05).clamp(-8.0, 8.0)
    return th + thd * 0.05, thd, -cost


def observe(th: torch.Tensor, thd: torch.Tensor) -> torch.Tensor:
    return torch.stack([torch.cos(th), torch.sin(th), thd], -1)


@torch.no_grad()
def q_true(actor, th: torch.Tensor, thd: torch.Tensor, first: torch.Tensor) -> torch.Tensor:
    """r(s, first) + discounted return of mu afterwards, TAIL steps (gamma^300 ~ 0.05)."""
    th, thd, ret = true_step(th, thd, first)
    disc = GAMMA
    for _ in range(TAIL):
        th, thd, r = true_step(th, thd, actor(observe(th, thd))[..., 0])
        ret = ret + disc * r
        disc *= GAMMA
    return ret


def planner_labels(agent: Agent, states: torch.Tensor, horizon: int, seed: int) -> torch.Tensor:
    """The first actions the agent's own planner picks at ``horizon`` (Agent.plan's settings
    and terminal value: SAC's soft V for a SAC learner), drawn from a generator seeded
    ``seed``."""
    st = PlannerSettings.from_config(agent.cfg, horizon, agent.low, agent.high)
    value = SoftStateValue(agent.actor, agent.critic_t, agent.alpha) if agent.sac else None
    return plan(states, st, agent.model, agent.actor, agent.actor_t, agent.critic_t,
                torch.Generator().manual_seed(seed), value=value).action


def labels(path: str, horizons: list[int], n: int = 256, reps: int = 4) -> None:
    agent = load_agent(path)
    gen = torch.Generator().manual_seed(0)
    idx = torch.randint(len(agent.buffer), (n,), generator=gen)
    s = torch.as_tensor(agent.buffer.obs[idx.numpy()], dtype=torch.float32)
    th, thd = torch.atan2(s[:, 1], s[:, 0]), s[:, 2]
    with torch.no_grad():
        mu = agent.actor(s)[:, 0]
        q_mu = q_true(agent.actor, th, thd, mu)
        grid = torch.linspace(-2.0, 2.0, 41)
        q_grid = q_true(agent.actor, th.repeat_interleave(41), thd.repeat_interleave(41),
                        grid.repeat(n)).view(n, 41)
        q_critic = torch.stack([agent.critic(s, g.expand(n, 1)).view(-1) for g in grid], 1)
        critic_best = grid[q_critic.argmax(1)]
    a = mu.clone().view(-1, 1).requires_grad_(True)
    slope = torch.autograd.grad(agent.critic(s, a).sum(), a)[0].view(-1)
    with torch.no_grad():
        adv_grid = q_grid.max(1).values - q_mu
        adv_critic = q_true(agent.actor, th, thd, critic_best) - q_mu
        adv_slope = q_true(agent.actor, th, thd, (mu + 0.1 * slope.sign()).clamp(-2, 2)) - q_mu
    print(f"\n{path}: {agent.env_steps} env steps, live H {agent.schedule.horizon}; true V^mu "
          f"mean {float(q_mu.mean()):.1f}; best 41-action grid advantage mean "
          f"{float(adv_grid.mean()):.2f}")
    print("| first action | adv mean | adv median | worse than mu | abs(a - mu) | spread |")
    print("|---|---|---|---|---|---|")
    row = lambda name, adv, act, spread="-": print(  # noqa: E731
        f"| {name} | {float(adv.mean()):+.2f} | {float(adv.median()):+.3f} | "
        f"{float((adv < -0.01).float().mean()):.0%} | {float((act - mu).abs().mean()):.2f} | "
        f"{spread} |")
    row("critic argmax over the grid", adv_critic, critic_best)
    row("mu + 0.1 sign(dQ/da) (DPG's direction)", adv_slope, (mu + 0.1 * slope.sign()))
    for horizon in horizons:
        with torch.no_grad():
            labs = torch.stack([planner_labels(agent, s, horizon, r)[:, 0]
                                for r in range(reps)])
            adv = torch.cat([q_true(agent.actor, th, thd, lab) - q_mu for lab in labs])
        row(f"planner label, H {horizon}", adv, labs[0], f"{float(labs.std(0).mean()):.2f}")


def apply_variant(agent: Agent, name: str) -> None:
    if name == "base":
        return
    if "=" in name:     # a live config change, as ``ros2 param set`` would make it
        field, value = name.split("=", 1)
        agent.set_param(field, type(agent.cfg.flat()[field])(value))
        return
    if name == "stage3":
        agent.schedule.apply(stage=FINETUNE, horizon=0)
    elif name.startswith("imitateH"):
        agent.schedule.apply(stage=IMITATION, horizon=int(name[8:]))
    elif name == "plan_every1":
        agent.cfg.planner.plan_every, agent.cfg.planner.label_memory = 1, 1
    elif name.startswith("trust"):
        bound = float(name[5:]) * float((agent.high - agent.low).max()) / 2
        planner = agent.plan

        def clamped(states, warm=None):
            out = planner(states) if warm is None else planner(states, warm)
            with torch.no_grad():
                mu = agent.actor(states)
            out.action = mu + (out.action - mu).clamp(-bound, bound)
            return out
        agent.plan = clamped
    elif name == "dpg":
        def ascend(actor, opt, obs, _labels):
            return ddpg.dpg_step(actor, agent.critic, opt, obs)
        ddpg.imitation_step = ascend
    else:
        raise SystemExit(f"unknown variant {name!r}")


def continue_run(path: str, steps: int, variant: str, env_seed: int, starts: int = 100) -> None:
    original = ddpg.imitation_step
    agent = load_agent(path)
    apply_variant(agent, variant)
    gen = torch.Generator().manual_seed(123)
    th0 = (torch.rand(starts, generator=gen) * 2 - 1) * math.pi
    thd0 = torch.rand(starts, generator=gen) * 2 - 1

    @torch.no_grad()
    def evaluate() -> str:
        th, thd, ret = th0.clone(), thd0.clone(), torch.zeros(starts)
        for _ in range(200):
            th, thd, r = true_step(th, thd, agent.actor(observe(th, thd))[:, 0])
            ret += r
        return (f"{float(ret.median()):.0f} / {float(ret.mean()):.0f} / "
                f"{float((ret < FAILED).float().mean()):.0%}")

    env = make_env(agent.cfg.trainer.env_id, seed=0)
    obs, _ = env.reset(seed=env_seed)
    agent.start_episode()
    cells, t_ep = [evaluate()], 0
    for t in range(1, steps + 1):
        a = agent.act(obs)
        nxt, r, term, trunc, _ = env.step(a)
        t_ep += 1
        agent.observe(obs, a, r, nxt, term, trunc)
        agent.update()
        obs = nxt
        if term or trunc:
            agent.end_episode()
            obs, _ = env.reset(seed=env_seed + t)
            agent.start_episode()
            t_ep = 0
        if t % 50 == 0:
            cells.append(evaluate())
    ddpg.imitation_step = original
    print(f"| {variant} | {env_seed} | " + " | ".join(cells) + " |", flush=True)


@dataclass
class StartRow:
    reset_seed: int
    theta0: float
    omega0: float
    ret: float
    turns: float        # net full rotations over the episode
    end_angle: float    # mean |angle| (rad, 0 = upright) over the last 50 steps


def net_turns(angles: list[float]) -> float:
    """Net rotations of a pendulum sampled at ``angles`` (wrapped to [-pi, pi], one sample per
    step: it turns less than half a circle between samples)."""
    wrapped = torch.tensor(angles, dtype=torch.float64)
    steps = torch.remainder(wrapped.diff() + math.pi, 2 * math.pi) - math.pi
    return float(steps.sum()) / (2 * math.pi)


def eval_starts(agent: Agent, episodes: int) -> list[StartRow]:
    """The agent's eval episodes as the trainer runs them (``Trainer.run_episode`` with
    ``explore=False`` on an env reset with ``seed + EVAL_SEED_OFFSET + i``)."""
    tc = agent.cfg.trainer
    env = make_env(tc.env_id, seed=tc.seed + EVAL_SEED_OFFSET)
    rows = []
    for i in range(episodes):
        seed = tc.seed + EVAL_SEED_OFFSET + i
        obs, _ = env.reset(seed=seed)
        agent.start_episode()
        angles, omega0, ret, done = [math.atan2(obs[1], obs[0])], float(obs[2]), 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(agent.act(obs, explore=False))
            ret += float(r)
            angles.append(math.atan2(obs[1], obs[0]))
            done = term or trunc
        rows.append(StartRow(seed, angles[0], omega0, ret, net_turns(angles),
                             sum(abs(a) for a in angles[-50:]) / len(angles[-50:])))
    return rows


def starts(path: str, episodes: int) -> None:
    agent = load_agent(path)
    rows = eval_starts(agent, episodes)
    print(f"\n{path}: {agent.env_steps} env steps, stage {agent.schedule.stage}, H "
          f"{agent.schedule.horizon}; eval mean {sum(r.ret for r in rows) / len(rows):.1f}")
    print("| reset seed | angle0 | omega0 | return | turns | mean abs angle, last 50 |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r.reset_seed} | {r.theta0:+.2f} | {r.omega0:+.2f} | {r.ret:.1f} | "
              f"{r.turns:+.1f} | {r.end_angle:.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("labels", "continue", "starts"))
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--horizons", default="10,5,3,2,1")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--variants", default="base,stage3")
    ap.add_argument("--episodes", type=int, default=10, help="starts: eval episodes shown")
    ap.add_argument("--repeats", type=int, default=1,
                    help="continue each variant this many times, with the training env reset "
                         "from different seeds (one window is one draw of a chaotic process)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    for path in args.checkpoints:
        if args.mode == "labels":
            labels(path, [int(h) for h in args.horizons.split(",")])
            continue
        if args.mode == "starts":
            starts(path, args.episodes)
            continue
        agent = load_agent(path)
        print(f"\n{path}: {agent.env_steps} env steps, stage {agent.schedule.stage}, H "
              f"{agent.schedule.horizon}; mu on 100 fixed starts every 50 env steps: median / "
              "mean return / share never swung up")
        print("| variant | env seed | " + " | ".join(str(t) for t in range(0, args.steps + 1, 50))
              + " |")
        print("|---|---|" + "---|" * (args.steps // 50 + 1))
        for variant in args.variants.split(","):
            for rep in range(args.repeats):
                continue_run(path, args.steps, variant, 777 + 1000 * rep)


if __name__ == "__main__":
    main()
