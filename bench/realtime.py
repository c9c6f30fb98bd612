"""Issue-16 bench 4b: the real-time robot. Robot seconds to the first evaluation >= -200.

    .venv/bin/python bench/realtime.py [--seeds 5] [--methods gtmbmf,ddpg]
                                       [--robot-seconds 90] [--out runs/realtime]
                                       [--set NAME=VALUE ...]

(re-runs itself inside tools/in_netns.sh). Per (method, seed): the 4-process graph of
bench/rt_graph.py with config/pendulum_realtime.yaml, i.e. the shipped pendulum GT-Mb-Mf
config with the sim in real-time mode at 50 Hz (``lockstep: false``, ``control_rate: 50``), no
evaluation on the robot (``eval_every: 0``) and the evaluator node on its own simulated copy:
a snapshot of the weights every ``--eval-every-robot-s`` robot-seconds (the first weights to
arrive after each step of the grid, stamped with the robot's training transitions so far),
``--eval-episodes`` deterministic episodes each, the trainer's reset seeds. DDPG: the same file
with ``algo: ddpg``. The robot runs ``--robot-seconds`` (training transitions = that x 50);
robot seconds = training transitions the robot had produced when the evaluated weights
arrived / 50 Hz.

Reported per run and as medians: the first evaluation >= -200 and the sustained one (after
which every evaluation stays >= -200; none if the last one is below); transitions dropped
(learner ``lost`` + every ``dropped/transition/*``, and sim-sent vs learner-ingested after a
drain); achieved UTD per stage; the sim's achieved step rate. Results: runs/realtime/
<method>_s<seed>.json (a seed whose file exists is skipped: resumable), summary.json and
summary.csv.

CPU (2 shared cores): one 10-episode evaluation of the pendulum costs ~0.4 s of one core, so
every 2 robot-seconds it would take ~20 % of a core from the learner; the evaluator therefore
runs under nice 10 with a snapshot queue (queue_size 10000): the snapshots carry their robot
stamps, so evaluating them later, when the learner leaves CPU free or after the robot
stopped, gives the same numbers.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rt_graph import REPO, RealtimeGraph, ensure_netns, number, write_params  # noqa: E402

THRESHOLD = -200.0
RATE = 50.0


def crossings(rows: list[dict], threshold: float = THRESHOLD) -> tuple[dict | None, dict | None]:
    """(first row >= threshold, first row after which every row is >= threshold)."""
    first = next((r for r in rows if r["eval_return"] >= threshold), None)
    sustained = None
    for r in reversed(rows):
        if r["eval_return"] < threshold:
            break
        sustained = r
    return first, sustained


def read_evals(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open() as f:
        rows = [{"robot_steps": int(r["robot_steps"]), "env_steps": int(r["env_steps"]),
                 "weights_version": int(r["weights_version"]), "stage": int(r["stage"]),
                 "eval_return": float(r["eval_return"]), "eval_s": float(r["eval_s"])}
                for r in csv.DictReader(f) if r.get("eval_s")]
    return sorted(rows, key=lambda r: (r["robot_steps"], r["weights_version"]))


def utd_by_stage(samples: list[dict], updates_per_step: int) -> dict:
    """Per stage, from the learner_status series: robot seconds at the stage's first sample,
    update() calls per ingested transition (each trains updates_per_step actor-critic steps
    today; a learner that reports its achieved UTD itself is read as well)."""
    out: dict[str, dict] = {}
    for s in sorted({x["stage"] for x in samples if x["stage"] > 0}):
        xs = [x for x in samples if x["stage"] == s]
        a, b = xs[0], xs[-1]
        d_ing = b["env_steps"] - a["env_steps"]
        d_upd = b["updates"] - a["updates"]
        row = {"robot_s_at_start": round(a["sent"] / RATE, 2),
               "robot_s_in_stage": round((b["sent"] - a["sent"]) / RATE, 2),
               "ingested": d_ing,
               "update_calls_per_ingested": round(d_upd / d_ing, 3) if d_ing > 0 else None,
               "update_calls_x_ups_per_robot_transition": round(
                   d_upd * updates_per_step / (b["sent"] - a["sent"]), 3)
               if b["sent"] > a["sent"] else None}
        reported = {}
        for key in sorted({k for x in xs for k in x["utd_keys"]}):
            vals = [x["utd_keys"][key] for x in xs if key in x["utd_keys"]
                    and math.isfinite(x["utd_keys"][key])]
            if vals:
                reported[key] = round(sorted(vals)[len(vals) // 2], 3)
        row["learner_reported"] = reported or None
        out[str(s)] = row
    return out


def step_rate(samples: list[dict]) -> float | None:
    """The sim's achieved training transitions per second while it ran (1 Hz sim_status)."""
    xs = [x for x in samples if 0 < x["sent"]]
    if len(xs) < 2 or xs[-1]["t"] <= xs[0]["t"]:
        return None
    return round((xs[-1]["sent"] - xs[0]["sent"]) / (xs[-1]["t"] - xs[0]["t"]), 2)


def run_one(method: str, seed: int, a: argparse.Namespace, out: Path) -> dict:
    run_dir = out / f"{method}_s{seed}"
    if run_dir.exists():
        shutil.rmtree(run_dir)          # a run cut short: start it again
    total = int(round(a.robot_seconds * RATE))
    shared = {"seed": seed, "total_steps": total, "eval_every": 0,
              "eval_episodes": a.eval_episodes, "out_dir": str(run_dir / "run")}
    if method == "ddpg":
        shared["algo"] = "ddpg"
    shared.update(a.set)                 # --set: a variant of the shipped config (own --out)
    params = write_params(run_dir / "params.yaml", shared, {
        "sim": {"lockstep": False, "control_rate": RATE, "wait_for_recorder": True},
        "learner": {"exit_when_done": False},
        "evaluator": {"eval_period_s": 0.0, "eval_every_versions": 0,
                      "eval_every_steps": int(round(a.eval_every_robot_s * RATE)),
                      "queue_size": 10_000}})
    from gtmbmf_ros.core.config import load_config
    ups = load_config(params).learn.updates_per_step
    samples, t_start = [], time.monotonic()
    with RealtimeGraph(params, run_dir / "logs", a.evaluator_nice) as g:
        g.start()
        deadline = g.t0 + a.robot_seconds * 3 + 120
        sent = 0
        while sent < total:
            if time.monotonic() > deadline:
                raise TimeoutError(f"the robot sent {sent} of {total} transitions in time")
            time.sleep(0.5)
            g.check_alive()
            ls, ss = g.latest("learner_status"), g.latest("sim_status")
            sent = int(number(ss.get("sent_train"), 0))
            if ls:
                samples.append({
                    "t": round(time.monotonic() - g.t0, 2), "sent": sent,
                    "stage": int(number(ls.get("stage"), 0)),
                    "env_steps": int(number(ls.get("env_steps"), 0)),
                    "updates": int(number(ls.get("updates"), 0)),
                    "backlog": int(number(ls.get("backlog", ls.get("inbox")), -1)),
                    "utd_keys": {k: number(v) for k, v in ls.items() if "utd" in k.lower()}})
        robot_wall = time.monotonic() - g.t0
        # the robot stopped: let the learner take what it still holds (no robot time)
        drained = True
        try:
            g.wait(lambda: int(number(g.latest("learner_status").get("env_steps"), 0))
                   >= total, a.drain_s, "the learner to ingest every transition")
        except TimeoutError:
            drained = False
        ls, ss = g.fresh("learner_status"), g.fresh("sim_status")
        codes = g.stop(("sim", "policy", "learner"))
        # the evaluator finishes its queue of stamped snapshots
        try:
            g.wait(lambda: g.fresh("evaluator_status").get("pending") == "0",
                   a.eval_drain_s, "the evaluator's queue")
        except TimeoutError:
            pass
        es = g.fresh("evaluator_status")
        codes.update(g.stop(("evaluator",)))
    rows = read_evals(run_dir / "run" / "evals_offline.csv")
    first, sustained = crossings(rows)
    sent = int(number(ss.get("sent_train"), 0))
    ingested = int(number(ls.get("env_steps"), 0))
    dropped = {k: int(number(v, 0)) for k, v in ls.items() if k.startswith("dropped/")}
    utd_reported = any(s["utd_keys"] for s in samples)
    result = {
        "method": method, "seed": seed, "robot_seconds": a.robot_seconds,
        "eval_every_robot_s": a.eval_every_robot_s, "eval_episodes": a.eval_episodes,
        "robot_s_first": first["robot_steps"] / RATE if first else None,
        "robot_s_sustained": sustained["robot_steps"] / RATE if sustained else None,
        "env_steps_first": first["env_steps"] if first else None,
        "evaluations": len(rows), "evaluator_pending_at_end": int(number(es.get("pending"), -1)),
        "evaluator_skipped": int(number(es.get("skipped"), -1)),
        "best_eval": max((r["eval_return"] for r in rows), default=None),
        "last_eval": rows[-1]["eval_return"] if rows else None,
        "sim_sent": sent, "learner_ingested": ingested, "drained": drained,
        "not_ingested": sent - ingested, "lost": int(number(ls.get("lost"), 0)),
        "dropped": dropped,
        "transitions_dropped": int(number(ls.get("lost"), 0)) + sum(
            v for k, v in dropped.items() if k.startswith("dropped/transition/")),
        "robot_steps_per_s": step_rate(samples) or round(sent / robot_wall, 2),
        "backlog_max": max((s["backlog"] for s in samples), default=None),
        "backlog_at_robot_end": samples[-1]["backlog"] if samples else None,
        "utd_by_stage": utd_by_stage(samples, ups),
        "utd_todo": None if utd_reported else (
            "TODO: learner_status reports no achieved-UTD key yet (issue 16 item 1, h/session); "
            "utd_by_stage shows update() calls per transition derived from its 'updates' and "
            "'env_steps' counters, not the learner's own figure"),
        "exit_codes": codes, "wall_s": round(time.monotonic() - t_start, 1),
        "evals": [[r["robot_steps"], r["weights_version"], round(r["eval_return"], 2)]
                  for r in rows],
    }
    (out / f"{method}_s{seed}.json").write_text(json.dumps(result, indent=1))
    return result


def median(xs: list[float | None]) -> float | None:
    vals = sorted(math.inf if x is None else x for x in xs)
    if not vals:
        return None
    n = len(vals)
    m = vals[n // 2] if n % 2 else (vals[n // 2 - 1] + vals[n // 2]) / 2
    return None if math.isinf(m) else m


def summarise(out: Path, methods: list[str]) -> dict:
    summary = {}
    lines = [["method", "seed", "robot_s_first", "robot_s_sustained", "transitions_dropped",
              "not_ingested", "robot_steps_per_s", "evaluations"]]
    for m in methods:
        rs = [json.loads(p.read_text()) for p in sorted(out.glob(f"{m}_s*.json"))]
        if not rs:
            continue
        for r in rs:
            lines.append([m, r["seed"], r["robot_s_first"], r["robot_s_sustained"],
                          r["transitions_dropped"], r["not_ingested"],
                          r["robot_steps_per_s"], r["evaluations"]])
        summary[m] = {"seeds": [r["seed"] for r in rs],
                      "median_robot_s_first": median([r["robot_s_first"] for r in rs]),
                      "median_robot_s_sustained": median([r["robot_s_sustained"] for r in rs]),
                      "robot_s_first": [r["robot_s_first"] for r in rs],
                      "robot_s_sustained": [r["robot_s_sustained"] for r in rs],
                      "transitions_dropped": sum(r["transitions_dropped"] for r in rs),
                      "not_ingested": [r["not_ingested"] for r in rs],
                      "utd_by_stage": {r["seed"]: r["utd_by_stage"] for r in rs},
                      "utd_todo": next((r["utd_todo"] for r in rs if r["utd_todo"]), None)}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    with (out / "summary.csv").open("w", newline="") as f:
        csv.writer(f).writerows(lines)
    return summary


def fmt(x: float | None) -> str:
    return "never" if x is None else f"{x:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--methods", default="gtmbmf,ddpg")
    ap.add_argument("--robot-seconds", type=float, default=90.0,
                    help="robot time per run (training transitions = this x 50)")
    ap.add_argument("--eval-every-robot-s", type=float, default=2.0)
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--evaluator-nice", type=int, default=10)
    ap.add_argument("--drain-s", type=float, default=30.0,
                    help="after the robot stopped, wait this long for the learner to ingest")
    ap.add_argument("--eval-drain-s", type=float, default=600.0,
                    help="after the robot stopped, wait this long for the evaluator's queue")
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "realtime")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a /** value of the shipped file for every method, e.g. "
                    "--set plan_every=4 (repeatable; give the variant its own --out)")
    a = ap.parse_args()
    import yaml
    a.set = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in a.set)}
    ensure_netns(__file__)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))   # finally-blocks end the graph
    methods = a.methods.split(",")
    a.out.mkdir(parents=True, exist_ok=True)
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        for m in methods:            # interleaved: machine noise hits both alike
            if (a.out / f"{m}_s{seed}.json").exists():
                print(f"{m} seed {seed}: done before, skipped", flush=True)
                continue
            r = run_one(m, seed, a, a.out)
            print(f"{m} seed {seed}: first eval >= {THRESHOLD:.0f} at "
                  f"{fmt(r['robot_s_first'])} robot-s, sustained from "
                  f"{fmt(r['robot_s_sustained'])}; {r['evaluations']} evals; dropped "
                  f"{r['transitions_dropped']}, sent {r['sim_sent']} ingested "
                  f"{r['learner_ingested']}; {r['robot_steps_per_s']} robot steps/s; "
                  f"{r['wall_s']} s", flush=True)
    s = summarise(a.out, methods)
    print(f"\nreal-time pendulum at {RATE:.0f} Hz, {a.robot_seconds:g} robot-s per run, "
          f"eval every {a.eval_every_robot_s:g} robot-s x {a.eval_episodes} episodes "
          f"(off-robot)")
    for m, v in s.items():
        print(f"{m:7s} seeds {v['seeds']}: median robot-s to first eval >= -200 "
              f"{fmt(v['median_robot_s_first'])} (per seed {v['robot_s_first']}), sustained "
              f"{fmt(v['median_robot_s_sustained'])} (per seed {v['robot_s_sustained']}); "
              f"transitions dropped {v['transitions_dropped']}; not ingested at the end "
              f"{v['not_ingested']}")
        for seed, stages in v["utd_by_stage"].items():
            print(f"        seed {seed} UTD by stage: {json.dumps(stages)}")
        if v["utd_todo"]:
            print(f"        {v['utd_todo']}")
    if "gtmbmf" in s and "ddpg" in s:
        g, d = s["gtmbmf"]["median_robot_s_first"], s["ddpg"]["median_robot_s_first"]
        ok = g is not None and g <= 30 and (d is None or g < d)
        print(f"target (GT-Mb-Mf within 30 robot-s and sooner than DDPG): "
              f"{'met' if ok else 'NOT met'} ({fmt(g)} vs DDPG {fmt(d)})")
    print(f"results in {a.out}/ (per-run JSON, summary.json, summary.csv)")


if __name__ == "__main__":
    main()
