"""Issue-6 soak: the 3-node graph in real-time mode for a long time, with random live parameter
changes; memory per node, message loss on the reliable topics, crashes.

    tools/in_netns.sh .venv/bin/python bench/soak.py [--duration 600] [--rate 50] [--seed 0]

The sim steps at ``--rate`` Hz (``lockstep: false``, zero-order hold) for ``--duration``
seconds; every ``--change-every`` s a seeded random valid change goes to the learner
(learning rates, batch size, planner samples, noise, tau, weights_every, stage/H) or to the
policy (explore). A probe (this process) checks that observation, transition and command seq
numbers have no gaps; the learner counts gaps too (``lost``) and inbox overflows
(``dropped/transition/backlog``). RSS (VmRSS from /proc/PID/status) of every node is sampled
every few seconds; "start" is taken after a warm-up (allocator and torch caches fill first).
At the end every node gets SIGINT and must exit 0. Prints a table; ``--json`` writes it.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

SOAK = {"actor_hidden": [64, 64], "critic_hidden": [64, 64], "model_hidden": [64],
        "batch_size": 64, "learning_starts": 256, "random_steps": 500, "plan_batch": 32,
        "pretrain_episodes": 2, "horizon": 3, "reduce_every": 3, "total_steps": 10**9,
        "eval_every": 5, "eval_episodes": 1, "checkpoint_every": 5, "weights_every": 20,
        "updates_per_step": 1, "model_updates_per_step": 1, "num_samples": 20,
        "status_period": 1.0}
SIM_ONLY = {"lockstep": False}


def params_file(path: Path, rate: float, out_dir: Path) -> Path:
    """config/pendulum.yaml with the soak settings. A `-p` override is a `/**` entry, which
    the params file's own `/sim` block (lockstep, control_rate) would beat: write a file."""
    import yaml

    data = yaml.safe_load((REPO / "config" / "pendulum.yaml").read_text())
    data["/**"]["ros__parameters"].update(
        {k: v for k, v in SOAK.items() if k in data["/**"]["ros__parameters"]},
        out_dir=str(out_dir))
    data.setdefault("/sim", {"ros__parameters": {}})["ros__parameters"].update(
        SIM_ONLY, control_rate=float(rate))
    data.setdefault("/learner", {"ros__parameters": {}})["ros__parameters"].update(
        {k: v for k, v in SOAK.items() if k not in data["/**"]["ros__parameters"]})
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def random_change(rng: random.Random, stage: int) -> tuple[str, dict]:
    """A valid live change for the learner (or the policy), given the current stage."""
    kind = rng.choice(["lr", "batch", "samples", "noise", "tau", "weights", "schedule",
                       "explore", "sampling"])
    if kind == "lr":
        return "learner", {rng.choice(["actor_lr", "critic_lr", "model_lr"]):
                           10 ** rng.uniform(-4.5, -2.5)}
    if kind == "batch":
        return "learner", {"batch_size": rng.choice([32, 48, 64, 96])}
    if kind == "samples":
        return "learner", {"num_samples": rng.randint(5, 30)}
    if kind == "noise":
        return "learner", {"exploration_noise": round(rng.uniform(0.05, 0.3), 3)}
    if kind == "tau":
        return "learner", {"tau": round(rng.uniform(0.001, 0.02), 4)}
    if kind == "weights":
        return "learner", {"weights_every": rng.randint(5, 50)}
    if kind == "sampling":
        return "learner", {"plan_sampling": rng.choice(["uniform", "policy", "mixed"])}
    if kind == "explore":
        return "policy", {"explore": rng.random() < 0.8}
    if stage == 1:
        return "learner", {"pretrain_episodes": rng.randint(1, 4)}
    if stage == 2:
        return "learner", {"horizon": rng.randint(1, 4)}
    return "learner", {"stage": 2, "horizon": rng.randint(1, 3)}     # back to imitation


def gaps(seqs: list[int]) -> int:
    """Messages missing between the first and the last seq received (duplicates count 0)."""
    s = sorted(set(seqs))
    return 0 if not s else (s[-1] - s[0] + 1) - len(s)


def soak(duration: float, rate: float = 50.0, seed: int = 0, change_every: float = 5.0,
         warmup: float | None = None, out: Path | None = None, log=print,
         min_changes: int = 0, min_rss_samples: int = 0,
         max_duration: float | None = None) -> dict:
    """Run for ``duration`` s, and beyond it (up to ``max_duration``) until at least
    ``min_changes`` parameter changes were sent and every node has ``min_rss_samples`` RSS
    samples: on a loaded machine a change can take seconds, and a test that needs a number
    of them waits for them rather than for a time."""
    from probe import Probe
    from reliability import rss_kb
    from rosnet import RosNet, netns_problem

    from gtmbmf_ros.core.checkpoint import load_checkpoint

    problem = netns_problem()
    if problem:
        raise SystemExit(problem)
    rng = random.Random(seed)
    warmup = min(60.0, duration / 5) if warmup is None else warmup
    out = Path(out or tempfile.mkdtemp(prefix="soak_"))
    net = RosNet(log_dir=out / "logs")
    probe = Probe(net.domain_id)
    try:
        dims = {"obs_dim": 3, "act_dim": 1}
        for name in ("observation", "transition", "command"):
            probe.listen(name, dims)
        for name in ("learner_status", "sim_status", "policy_status"):
            probe.listen(name, status=True)
        out.mkdir(parents=True, exist_ok=True)
        args = ["--ros-args", "--params-file",
                str(params_file(out / "soak_params.yaml", rate, out / "run"))]
        procs = {n: net.spawn_node(f"gtmbmf_ros.nodes.{n}", args)
                 for n in ("learner", "policy", "sim")}
        probe.wait_for(lambda: probe.messages("transition"), 60, "the first transition")
        t0 = time.monotonic()
        rss: dict[str, list[tuple[float, int]]] = {n: [] for n in procs}
        changes = {"sent": 0, "accepted": 0, "refused": []}
        last = {"learner": {}, "policy": {}}
        next_change = t0 + change_every
        next_rss = t0
        def more() -> bool:
            elapsed = time.monotonic() - t0
            if elapsed < duration:
                return True
            short = changes["sent"] < min_changes or \
                min(len(v) for v in rss.values()) < min_rss_samples
            if short and max_duration is not None and elapsed >= max_duration:
                raise TimeoutError(
                    f"after {elapsed:.0f} s: {changes['sent']} of {min_changes} parameter "
                    f"changes sent, RSS samples {[len(v) for v in rss.values()]} of "
                    f"{min_rss_samples}")
            return short

        while more():
            now = time.monotonic()
            dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
            if dead:
                raise RuntimeError(f"node(s) died during the soak: {dead}\n{net.all_output()}")
            if now >= next_rss:
                for n, p in procs.items():
                    kb = rss_kb(p.pid)
                    if kb is not None:
                        rss[n].append((now - t0, kb))
                next_rss = now + 5.0
            if now >= next_change:
                st = probe.messages("learner_status")
                stage = int(st[-1]["stage"]) if st else 1
                node, change = random_change(rng, stage)
                changes["sent"] += 1
                if "stage" in change:
                    r = probe.set_params_atomically(f"/{node}", change)
                    ok, reason = r.successful, r.reason
                else:
                    [r] = probe.set_params(f"/{node}", change)
                    ok, reason = r.successful, r.reason
                if ok:
                    changes["accepted"] += 1
                    last[node].update(change)
                else:
                    changes["refused"].append((change, reason))
                next_change = now + change_every
            time.sleep(0.2)
        elapsed = time.monotonic() - t0
        # the last changes are in force (horizon/stage move with the schedule: left out)
        applied = {}
        for node, values in last.items():
            names = [k for k in values if k not in ("stage", "horizon", "pretrain_episodes")]
            if names:
                got = probe.get_params(f"/{node}", names)
                applied[node] = all(math.isclose(got[k], values[k]) if isinstance(values[k],
                                                                                 float)
                                    else got[k] == values[k] for k in names)
        status = {k: probe.messages(k)[-1] for k in ("learner_status", "sim_status",
                                                     "policy_status")}
        codes = {}
        for n in ("sim", "policy", "learner"):    # the sim first: the learner drains, saves
            p = procs[n]
            os.killpg(p.pid, signal.SIGINT)
            try:
                codes[n] = p.wait(60)
            except Exception:
                codes[n] = None
        obs = [m["seq"] for m in probe.messages("observation")]
        trans = [m["seq"] for m in probe.messages("transition")]
        cmds = [m["seq"] for m in probe.messages("command")]
        ck = load_checkpoint(out / "run" / "checkpoint.pt")
        start_i = {n: next((i for i, (t, _) in enumerate(v) if t >= warmup), 0)
                   for n, v in rss.items()}
        mem = {n: {"first_mb": v[0][1] / 1024, "start_mb": v[start_i[n]][1] / 1024,
                   "end_mb": v[-1][1] / 1024, "max_mb": max(k for _, k in v) / 1024,
                   "growth_mb": (v[-1][1] - v[start_i[n]][1]) / 1024, "samples": len(v)}
               for n, v in rss.items()}
        ls = status["learner_status"]
        result = {
            "duration_s": round(elapsed, 1), "rate_hz": rate, "seed": seed,
            "warmup_s": warmup, "out": str(out),
            "sim_steps": int(status["sim_status"]["sim_steps"]),
            "steps_per_s": round(int(status["sim_status"]["sim_steps"]) / elapsed, 2),
            "observations": len(obs), "observation_gaps": gaps(obs),
            "observation_dups": len(obs) - len(set(obs)),
            "transitions": len(trans), "transition_gaps": gaps(trans),
            "transition_dups": len(trans) - len(set(trans)),
            "commands": len(cmds), "command_gaps": gaps(cmds),
            "learner_lost": int(ls["lost"]),
            "learner_backlog_drops": int(ls.get("dropped/transition/backlog", 0)),
            "learner_drops": sum(int(v) for k, v in ls.items() if k.startswith("dropped/")),
            "learner_env_steps": int(ls["env_steps"]), "learner_inbox": int(ls["inbox"]),
            "episodes": int(ls["episode"]), "stage": int(ls["stage"]),
            "checkpoint_env_steps": int(ck["agent"]["counters"]["env_steps"]),
            "param_changes": changes["sent"], "param_accepted": changes["accepted"],
            "param_refused": changes["refused"], "params_in_force": applied,
            "exit_codes": codes, "rss": mem,
        }
        return result
    except TimeoutError as exc:   # a service that did not answer: say what the nodes said
        raise TimeoutError(f"{exc}\n{net.all_output()[-8000:]}") from None
    finally:
        probe.close()
        net.close()


def table(r: dict) -> str:
    lines = [f"soak: {r['duration_s']} s real-time at {r['rate_hz']} Hz (seed {r['seed']}), "
             f"{r['sim_steps']} sim steps ({r['steps_per_s']}/s), {r['episodes']} training "
             f"episodes, stage {r['stage']}", "",
             "| node | RSS first MB | RSS after warm-up MB | RSS end MB | max MB | growth MB |",
             "|---|---|---|---|---|---|"]
    for n, m in r["rss"].items():
        lines.append(f"| {n} | {m['first_mb']:.1f} | {m['start_mb']:.1f} | {m['end_mb']:.1f} "
                     f"| {m['max_mb']:.1f} | {m['growth_mb']:+.1f} |")
    lines += ["", "| check | value |", "|---|---|"]
    for k in ("observations", "observation_gaps", "observation_dups", "transitions",
              "transition_gaps", "transition_dups", "commands", "command_gaps",
              "learner_lost", "learner_backlog_drops", "learner_drops", "learner_env_steps",
              "checkpoint_env_steps", "learner_inbox", "param_changes", "param_accepted",
              "param_refused", "params_in_force", "exit_codes"):
        lines.append(f"| {k} | {r[k]} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--change-every", type=float, default=5.0)
    ap.add_argument("--warmup", type=float, default=None)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    r = soak(a.duration, a.rate, a.seed, a.change_every, a.warmup, a.out)
    print(table(r))
    if a.json:
        a.json.write_text(json.dumps(r, indent=1, default=str))


if __name__ == "__main__":
    main()
