"""Issue-16 bench: the cost of GT-Mb-Mf's imitation stage, old config vs new, in one process.

    .venv/bin/python bench/imitation_speed.py [--steps 6] [--rounds 2] [--horizons 10,7,4,1]
        [--baseline-rev c842707] [--labels 40] [--profile]
        [--variants "fast pe4:plan_precision=fast,plan_every=4;..."]

Every variant starts from the same agent state (the shipped pendulum config after its 400
pre-training steps, trained here once) and then runs real imitation-stage env steps (act, env
step, observe, update; no evaluation) at each horizon of ``--horizons``. Variants take turns
for ``--steps`` env steps per horizon per round, so machine load hits all of them alike.
Env steps/s is given from process CPU time (what this process got, a ``plan_overlap``
variant's planner thread included: the robust cost figure on a shared machine) and from
wall-clock time (the speed: with plan_overlap, on two cores, above the CPU figure); the stage-wide figure weights every horizon equally,
as the schedule does (H drops by 1 every E_rd episodes).

"today" is the shipped config on the planner of ``--baseline-rev`` (read with git show and
called the way that revision's Agent.plan called it); every other variant runs this tree's
code. In the same run: the one-thread float32 matmul peak (256x256x256) and each variant's
planner GFLOP/s (the FLOPs of its rollouts and terminal values over the CPU time of its
planner calls), and the same for the rest of an env step (the learner's updates, counted by
torch's FlopCounterMode, over the CPU time the planner did not take).

``--labels N``: on N imitation plans (H 10 down to 1) of the new config, how often
precision=fast picks the same label as precision=exact. ``--profile``: where one planner
call's CPU time goes (c842707's code, this code's exact, fast and bf16 precision) at H 10 and
1, and the rest of an env step's update. ``--compile``: torch.compile of the model step
(inductor, needs a C++ compiler): compile time and per-step cost next to the eager step and
precision=fast's feature-major step, 8,192 rows (B 64 x K 128).
"""
from __future__ import annotations

import argparse
import copy
import statistics
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import torch
from torch import nn

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import common  # noqa: E402
from gtmbmf_ros.core.agent import Agent  # noqa: E402
from gtmbmf_ros.core.config import Config, load_config  # noqa: E402
from gtmbmf_ros.core.planner import PlannerSettings, plan  # noqa: E402
from gtmbmf_ros.core.trainer import env_spaces  # noqa: E402
from gtmbmf_ros.envs import make_env  # noqa: E402

CONFIG = str(ROOT / "config" / "pendulum.yaml")
# what the shipped pendulum config was before issue 16 (the knobs this bench varies)
TODAY = {"num_samples": 128, "plan_batch": 64, "plan_every": 1, "plan_precision": "exact"}
VARIANTS = {
    "today (c842707 planner)": {**TODAY},
    "today's config, this code": {**TODAY},
    "plan_precision fast": {**TODAY, "plan_precision": "fast"},
    "fast + plan_every 2": {**TODAY, "plan_precision": "fast", "plan_every": 2},
    "fast + plan_every 4": {**TODAY, "plan_precision": "fast", "plan_every": 4},
}
BASELINE = "today (c842707 planner)"


def old_planner(rev: str) -> types.ModuleType | None:
    """The planner module of ``rev``, run against this tree's networks (same math)."""
    try:
        src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:gtmbmf_ros/core/planner.py"],
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"no baseline planner at {rev} ({exc}); 'today' runs on this code", flush=True)
        return None
    mod = types.ModuleType(f"gtmbmf_ros.core._planner_{rev}")
    mod.__package__ = "gtmbmf_ros.core"
    exec(compile(src, f"{rev}:planner.py", "exec"), mod.__dict__)
    return mod


def linear_flops(net: nn.Module) -> int:
    """Multiply-adds x 2 of one row through every Linear of ``net``."""
    return sum(2 * m.in_features * m.out_features for m in net.modules()
               if isinstance(m, nn.Linear))


def plan_flops(agent: Agent, states: int) -> float:
    """float32 FLOPs of one planner call on ``states`` start states (rollouts, terminal value,
    the policy's own rollout for policy/mixed sampling)."""
    p, h = agent.cfg.planner, agent.schedule.horizon
    rows = states * p.num_samples
    model = sum(linear_flops(n) for n in agent.model.heads())
    value = linear_flops(agent.actor_t) + linear_flops(agent.critic_t)
    policy = states * h * (linear_flops(agent.actor) + linear_flops(agent.model.dynamics))
    return rows * (h * model + (value if p.terminal_value else 0)) + policy


class Run:
    """One variant: its own agent, env and timers."""

    def __init__(self, name: str, cfg: Config, state: dict, old: types.ModuleType | None):
        self.name, self.cfg = name, cfg
        self.env = make_env(cfg.trainer.env_id, seed=0)
        self.agent = Agent(*env_spaces(self.env), cfg, seed=0)
        self.agent.load_state_dict(copy.deepcopy(state))
        self.obs, _ = self.env.reset(seed=1)
        self.cpu: dict[int, float] = {}
        self.wall: dict[int, float] = {}
        self.steps: dict[int, int] = {}
        self.plan_cpu = self.plan_flops = 0.0
        self.plans = 0
        planner = self.agent.plan
        if old is not None:
            a = self.agent

            def planner(states):
                pc = a.cfg.planner
                return old.plan(states, a.schedule.horizon, pc.num_samples, a.model, a.actor,
                                a.actor_t, a.critic_t, a.cfg.learn.gamma, a.low, a.high,
                                pc.terminal_value, pc.include_policy, a.gen,
                                sampling=pc.plan_sampling, noise=pc.plan_noise)

        def timed(states, _planner=planner):
            t0 = time.thread_time()
            out = _planner(states)
            self.plan_cpu += time.thread_time() - t0
            self.plan_flops += plan_flops(self.agent, states.shape[0])
            self.plans += 1
            return out

        self.agent.plan = timed

    def run(self, horizon: int, steps: int) -> None:
        agent = self.agent
        agent.schedule.set(stage=2, horizon=horizon)
        # process CPU: a plan_overlap variant's planner thread counts too
        c0, w0 = time.process_time(), time.perf_counter()
        worker = agent.overlap.worker if agent.overlap is not None else None
        calls0, cpu0 = (worker.calls, worker.cpu_s) if worker else (0, 0.0)
        for _ in range(steps):
            action = agent.act(self.obs, explore=True)
            nxt, r, term, trunc, _ = self.env.step(action)
            agent.observe(self.obs, action, float(r), nxt, bool(term), bool(trunc))
            agent.update()
            self.obs = nxt if not (term or trunc) else self.env.reset()[0]
        self.cpu[horizon] = self.cpu.get(horizon, 0.0) + time.process_time() - c0
        self.wall[horizon] = self.wall.get(horizon, 0.0) + time.perf_counter() - w0
        self.steps[horizon] = self.steps.get(horizon, 0) + steps
        worker = agent.overlap.worker if agent.overlap is not None else None
        if worker is not None:      # the calls the planner thread made (timed in it)
            calls = worker.calls - calls0
            self.plans += calls
            self.plan_cpu += worker.cpu_s - cpu0
            self.plan_flops += calls * plan_flops(agent, agent.cfg.planner.plan_batch)

    def learner_flops(self) -> float:
        """FLOPs of one imitation-stage update() outside the planner (torch's count of the
        matmuls, forward and backward), on a copy of this variant's agent at H 5."""
        from torch.utils.flop_counter import FlopCounterMode
        cfg = copy.deepcopy(self.cfg)
        cfg.planner.plan_overlap = False        # the planner's FLOPs are counted apart
        agent = Agent(*env_spaces(self.env), cfg, seed=0)
        agent.load_state_dict(copy.deepcopy(self.agent.state_dict()))
        agent.schedule.set(stage=2, horizon=5)
        batch = agent.buffer.sample(cfg.learn.batch_size, np.random.default_rng(0))
        states = batch.obs[:cfg.planner.plan_batch] if cfg.planner.plan_batch else batch.obs
        labels = agent.plan(states)
        agent.plan = lambda _states: labels
        agent.update()                          # label_memory filled as in a running stage
        with FlopCounterMode(display=False) as counter:
            agent.update()
        agent.close()
        return float(counter.get_total_flops())

    def stage_rate(self, clock: dict[int, float]) -> float:
        """Env steps/s over a stage that spends equally many steps at every horizon."""
        return len(clock) / sum(clock[h] / self.steps[h] for h in clock)


def matmul_peak(n: int = 256, reps: int = 200, dtype: torch.dtype = torch.float32,
                m: int | None = None) -> float:
    """GFLOP/s of an (m or n) x n x n matmul in ``dtype`` on this thread (best of 5, CPU
    time)."""
    a, b = torch.randn(m or n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    a @ b
    best = float("inf")
    for _ in range(5):
        t0 = time.thread_time()
        for _ in range(reps):
            a @ b
        best = min(best, (time.thread_time() - t0) / reps)
    return 2 * (m or n) * n * n / best / 1e9


def compile_check(state: dict, cfg: Config, reps: int = 20) -> None:
    """torch.compile of WorldModel.step against the eager and the feature-major step."""
    env = make_env(cfg.trainer.env_id, seed=0)
    agent = Agent(*env_spaces(env), cfg, seed=0)
    agent.load_state_dict(copy.deepcopy(state))
    model = agent.model.requires_grad_(False)
    n = 64 * 128
    s, a = torch.randn(n, 3), torch.rand(n, 1) * 4 - 2
    x = torch.cat([s, a], 1).t().contiguous()
    fm = model.feature_major()
    hidden = fm.hidden_buffer(1024, x)
    with torch.no_grad():
        t0, c0 = time.perf_counter(), time.process_time()
        compiled = torch.compile(model.step)
        compiled(s, a)
        print(f"torch.compile of the model step: {time.perf_counter() - t0:.0f} s wall, "
              f"{time.process_time() - c0:.1f} s CPU in this process (plus compiler "
              f"subprocesses)", flush=True)
        steps = {"eager step": lambda: model.step(s, a), "compiled step": lambda: compiled(s, a),
                 "fast (feature-major, 1,024-row chunks)":
                     lambda: [fm(x[:, i:i + 1024], hidden) for i in range(0, n, 1024)]}
        cost = {k: [] for k in steps}
        for _ in range(reps):
            for k, f in steps.items():
                c0 = time.thread_time()
                f()
                cost[k].append(time.thread_time() - c0)
    print("model step on 8,192 rows, CPU ms (median): " + ", ".join(
        f"{k} {statistics.median(v) * 1e3:.2f}" for k, v in cost.items()))


def profile_parts(state: dict, cfg: Config, old: types.ModuleType | None,
                  reps: int = 8) -> None:
    """CPU ms of the planner's parts for B 64 x K 128 start rows, medians of ``reps``."""
    from gtmbmf_ros.core.networks import StateValue
    from gtmbmf_ros.core.planner import perturb_sequence, policy_sequence, sample_sequences
    from gtmbmf_ros.core.rollout import imagine, imagine_fast
    env = make_env(cfg.trainer.env_id, seed=0)
    agent = Agent(*env_spaces(env), cfg, seed=0)
    agent.load_state_dict(copy.deepcopy(state))
    a, rng = agent, np.random.default_rng(0)
    b, k = cfg.planner.plan_batch, cfg.planner.num_samples
    states = a.buffer.sample(b, rng).obs
    value = StateValue(a.actor_t, a.critic_t)
    for h in (10, 1):
        seqs = sample_sequences(b, k, h, a.low, a.high)
        rows = states.unsqueeze(1).expand(b, k, 3).reshape(b * k, 3)
        acts = seqs.reshape(b * k, h, -1)
        parts = {
            "sampling + mu's own rollout": lambda: perturb_sequence(
                policy_sequence(states, h, a.model, a.actor), k // 2, 0.3, a.low, a.high),
            "exact: model rollout": lambda: imagine(a.model, rows, 0.99, h, actions=acts),
            "exact: rollout + terminal value": lambda: imagine(a.model, rows, 0.99, h,
                                                               actions=acts, value=value),
            "fast: model rollout": lambda: imagine_fast(a.model, rows, 0.99, h, acts),
            "fast: rollout + terminal value": lambda: imagine_fast(a.model, rows, 0.99, h, acts,
                                                                   value),
            "bf16: rollout + terminal value": lambda: imagine_fast(
                a.model, rows, 0.99, h, acts, value, value_dtype=torch.bfloat16),
        }
        if old is not None:
            parts["c842707: model rollout"] = lambda: old.score_sequences(
                states, seqs, a.model, a.actor_t, a.critic_t, 0.99, False)
            parts["c842707: rollout + terminal value"] = lambda: old.score_sequences(
                states, seqs, a.model, a.actor_t, a.critic_t, 0.99, True)
        cost = {name: [] for name in parts}
        with torch.no_grad():
            for _ in range(reps):
                for name, f in parts.items():
                    c0 = time.thread_time()
                    f()
                    cost[name].append(time.thread_time() - c0)
        print(f"planner parts at H {h}, {b * k} rows, CPU ms: " + "; ".join(
            f"{name} {statistics.median(v) * 1e3:.1f}" for name, v in cost.items()))
    a.schedule.set(stage=2, horizon=5)
    a.cfg.planner.plan_every = a.cfg.learn.updates_per_step       # one planner call per step
    plan_fn, spent = a.plan, []

    def timed(s):
        c0 = time.thread_time()
        out = plan_fn(s)
        spent.append(time.thread_time() - c0)
        return out

    a.plan = timed
    total = []
    for _ in range(reps):
        c0 = time.thread_time()
        a.update()
        total.append(time.thread_time() - c0)
    print(f"the rest of an env step's update (4 critic + 4 imitation steps, targets, soft "
          f"updates, 1 model step), CPU ms: "
          f"{statistics.median([t - p for t, p in zip(total, spent)]) * 1e3:.1f}")


def pretrained_state(cfg: Config) -> dict:
    """The agent after the config's stage 1 (random steps, then DDPG), as the trainer runs it."""
    env = make_env(cfg.trainer.env_id, seed=0)
    agent = Agent(*env_spaces(env), cfg, seed=0)
    obs, _ = env.reset(seed=0)
    episode_steps = 0
    while agent.schedule.stage == 1:
        action = agent.act(obs, explore=True)
        nxt, r, term, trunc, _ = env.step(action)
        agent.observe(obs, action, float(r), nxt, bool(term), bool(trunc))
        agent.update()
        obs, episode_steps = nxt, episode_steps + 1
        if term or trunc:
            agent.end_episode()
            obs, _ = env.reset(seed=agent.schedule.episode)
    return agent.state_dict()


def label_agreement(cfg: Config, state: dict, plans: int, precision: str = "fast") -> None:
    """``precision`` (fast, bf16, or bf16rN: bf16 with plan_rescore N) vs exact on the same
    sampled sequences of real imitation plans."""
    name, rescore = precision, 0
    if precision.startswith("bf16r"):
        precision, rescore = "bf16", int(precision[len("bf16r"):])
    env = make_env(cfg.trainer.env_id, seed=0)
    agent = Agent(*env_spaces(env), cfg, seed=0)
    agent.load_state_dict(copy.deepcopy(state))
    rng = np.random.default_rng(0)
    same = total = 0
    diffs, moved = [], []
    for i in range(plans):
        h = 10 - i * 10 // plans
        states = agent.buffer.sample(cfg.planner.plan_batch, rng).obs
        st = PlannerSettings(**{**vars(PlannerSettings.from_config(cfg, h, agent.low,
                                                                    agent.high)),
                                "precision": "exact"})
        g = agent.gen.get_state()
        exact = plan(states, st, agent.model, agent.actor, agent.actor_t, agent.critic_t,
                     agent.gen)
        agent.gen.set_state(g)
        fast = plan(states, PlannerSettings(**{**vars(st), "precision": precision,
                                               "rescore": rescore}), agent.model,
                    agent.actor, agent.actor_t, agent.critic_t, agent.gen)
        equal = (exact.action == fast.action).all(1)
        same += int(equal.sum())
        total += states.shape[0]
        diffs.append(float((exact.best_score - fast.best_score).abs().max()))
        moved += (exact.action - fast.action).abs().max(1).values[~equal].tolist()
    print(f"labels: precision={name} picked the exact label for {same} of {total} start states "
          f"({plans} plans, H 10..1); largest |best-score difference| {max(diffs):.2e}; "
          f"where the label differs, it moved by {np.mean(moved) if moved else 0:.3f} on "
          f"average (action range {float(agent.high[0] - agent.low[0]):g})")


def parse_variants(text: str) -> dict[str, dict]:
    """Today's two rows plus 'name:key=value,...' overrides of today's config."""
    import yaml
    out = {k: VARIANTS[k] for k in (BASELINE, "today's config, this code")}
    for name, sets in common.parse_variants(text).items():
        out[name] = {**TODAY, **{k: yaml.safe_load(v) for k, v in sets.items()}}
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=6, help="env steps per horizon per round")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--horizons", default="10,7,4,1")
    ap.add_argument("--baseline-rev", default="c842707")
    ap.add_argument("--labels", type=int, default=0, help="plans for the label check")
    ap.add_argument("--labels-checkpoint", help="a trainer checkpoint.pt whose agent the label "
                    "check uses (default: the agent after stage 1)")
    ap.add_argument("--labels-precision", default="fast",
                    help="the precisions the label check compares with exact: fast,bf16 "
                    "(bf16r8: bf16 with plan_rescore 8)")
    ap.add_argument("--compile", action="store_true", help="also time torch.compile")
    ap.add_argument("--profile", action="store_true", help="also time the planner's parts")
    ap.add_argument("--variants", help="the variants next to today's, replacing the built-in "
                    "ones: 'name:key=value,key=value;name2:...' (overrides of today's config)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    horizons = [int(h) for h in args.horizons.split(",")]
    base = load_config(CONFIG, {**TODAY, "seed": 0})
    t0 = time.perf_counter()
    state = pretrained_state(base)
    print(f"stage 1 trained once ({time.perf_counter() - t0:.0f} s wall)", flush=True)
    if args.labels:
        from gtmbmf_ros.core.checkpoint import load_checkpoint
        label_state = (load_checkpoint(args.labels_checkpoint)["agent"]
                       if args.labels_checkpoint else state)
        for precision in args.labels_precision.split(","):
            label_agreement(load_config(CONFIG, VARIANTS["plan_precision fast"]), label_state,
                            args.labels, precision)
    if args.compile:
        compile_check(state, base)
    old = old_planner(args.baseline_rev)
    if args.profile:
        profile_parts(state, base, old)
    if args.rounds == 0:          # only the extras (--labels, --compile, --profile)
        return
    variants = parse_variants(args.variants) if args.variants else VARIANTS
    # a variant with other networks (learner=sac, critic_layer_norm=true) cannot load the
    # shipped config's weights: it starts from a stage 1 of its own, with the same seed
    def networks(cfg):
        """What a pre-trained state must match: the learner and every network setting."""
        return cfg.learn.learner, repr(vars(cfg.model))

    states = {networks(base): state}
    runs = []
    for name, over in variants.items():
        cfg = load_config(CONFIG, over)
        if networks(cfg) not in states:
            states[networks(cfg)] = pretrained_state(load_config(
                CONFIG, {**TODAY, "seed": 0, "learner": cfg.learn.learner,
                         **vars(cfg.model)}))
        runs.append(Run(name, cfg, states[networks(cfg)],
                        old if name == BASELINE else None))
    peaks, peaks_bf16 = [], []
    for r in range(args.rounds):
        for h in horizons:
            for run in runs:
                run.run(h, args.steps)
        peaks.append(matmul_peak())
        peaks_bf16.append(matmul_peak(dtype=torch.bfloat16, m=8192, reps=20))
        print(f"round {r + 1}/{args.rounds} done ({time.perf_counter() - t0:.0f} s wall)",
              flush=True)
    ref = next(r for r in runs if r.name == BASELINE)
    print(f"\nimitation stage, shipped pendulum config, horizons {horizons}, "
          f"{args.rounds} x {args.steps} env steps per horizon per variant, 1 thread")
    print("| variant | env steps/s (CPU) | x today | env steps/s (wall) | x today | "
          "planner calls per env step | planner ms (CPU) | planner GFLOP/s | "
          "rest of the step: GFLOP, ms (CPU), GFLOP/s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for run in runs:
        cpu, wall = run.stage_rate(run.cpu), run.stage_rate(run.wall)
        n = sum(run.steps.values())
        # the learner's updates, env step and act: the CPU time the planner did not take
        rest_s = (sum(run.cpu.values()) - run.plan_cpu) / n
        rest_flops = run.learner_flops()
        print(f"| {run.name} | {cpu:.2f} | {cpu / ref.stage_rate(ref.cpu):.2f} | {wall:.2f} | "
              f"{wall / ref.stage_rate(ref.wall):.2f} | {run.plans / n:.2f} | "
              f"{run.plan_cpu / max(run.plans, 1) * 1e3:.1f} | "
              f"{run.plan_flops / max(run.plan_cpu, 1e-9) / 1e9:.1f} | "
              f"{rest_flops / 1e9:.2f}, {rest_s * 1e3:.1f}, "
              f"{rest_flops / max(rest_s, 1e-9) / 1e9:.1f} |")
    for run in runs:
        print(f"  {run.name}: CPU s per env step by H: " + ", ".join(
            f"H{h} {run.cpu[h] / run.steps[h]:.3f}" for h in horizons))
    print(f"matmul peak, one thread, float32 256x256x256: {statistics.median(peaks):.0f} GFLOP/s "
          f"(median of {args.rounds} rounds, each the best of 5, CPU time); bfloat16 "
          f"8192x256x256 (the terminal value's hidden layer at B x K = 8,192): "
          f"{statistics.median(peaks_bf16):.0f} GFLOP/s")


if __name__ == "__main__":
    main()
