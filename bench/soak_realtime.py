"""Issue-16 bench 4c: a real-time soak with the shipped GT-Mb-Mf config (not a cheap one).

    .venv/bin/python bench/soak_realtime.py [--duration 600] [--seed 0] [--json FILE]

(re-runs itself inside tools/in_netns.sh). The graph of bench/rt_graph.py with
config/pendulum_realtime.yaml as shipped (sim at 50 Hz, no evaluation on the robot, the
evaluator every 5 robot-seconds with queue 1, as a user runs it), except total_steps, so the
run outlasts ``--duration``. Unlike bench/soak.py (issue 6: cheap networks, random live
parameter changes) this one keeps the shipped settings, so the learner works as hard as it
does on a robot. Checks:

* 0 transitions lost: the probe's observation/transition/command seq numbers have no gaps,
  the learner counts no ``lost`` and no ``dropped/transition/*``, and after ``--drain-s`` the
  learner has ingested what the sim sent (what it has not is reported as the backlog left);
* backlog bounded: every few seconds sent - ingested (sim_status sent_train - learner_status
  env_steps) and the learner's own ``backlog`` key (``inbox`` until the decoupled learner
  reports one): first, max, last, and the slope over the second half (transitions/min);
* RSS bounded: VmRSS of every node from /proc every ``--rss-every`` s: first, after the
  warm-up, last, max, growth after the warm-up and its second-half slope (MB/min);
* every node exits 0 on SIGINT at the end.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rt_graph import REPO, RealtimeGraph, ensure_netns, number, write_params  # noqa: E402


def gaps(seqs: list[int]) -> int:
    s = sorted(set(seqs))
    return 0 if not s else (s[-1] - s[0] + 1) - len(s)


def slope_per_min(points: list[tuple[float, float]]) -> float | None:
    """Least-squares slope of the second half of (t seconds, y), per minute."""
    pts = points[len(points) // 2:]
    if len(pts) < 3:
        return None
    n = len(pts)
    mt = sum(t for t, _ in pts) / n
    my = sum(y for _, y in pts) / n
    den = sum((t - mt) ** 2 for t, _ in pts)
    return None if den == 0 else 60 * sum((t - mt) * (y - my) for t, y in pts) / den


def series(points: list[tuple[float, float]]) -> dict:
    ys = [y for _, y in points]
    if not ys:
        return {}
    half = ys[len(ys) // 2:]
    return {"first": ys[0], "max": max(ys), "last": ys[-1], "max_second_half": max(half),
            "median": sorted(ys)[len(ys) // 2], "samples": len(ys),
            "slope_second_half_per_min": slope_per_min(points)}


def soak(duration: float, seed: int, out: Path, rss_every: float, warmup: float,
         drain_s: float, nice: int, log=print) -> dict:
    from reliability import rss_kb

    run = out / "run"
    params = write_params(out / "params.yaml", {"seed": seed, "total_steps": 10**9,
                                                 "out_dir": str(run)},
                          {"sim": {"wait_for_recorder": True},
                           "learner": {"exit_when_done": False}})
    rss: dict[str, list[tuple[float, float]]] = {}
    not_ingested: list[tuple[float, float]] = []
    backlog: list[tuple[float, float]] = []
    with RealtimeGraph(params, out / "logs", nice) as g:
        g.start()
        log(f"soak: robot running, {duration:g} s")
        next_rss = g.t0
        while (now := time.monotonic()) - g.t0 < duration:
            g.check_alive()
            t = now - g.t0
            if now >= next_rss:
                for n, pid in g.pids().items():
                    kb = rss_kb(pid)
                    if kb is not None:
                        rss.setdefault(n, []).append((t, kb / 1024))
                ls, ss = g.latest("learner_status"), g.latest("sim_status")
                if ls and ss:
                    not_ingested.append((t, number(ss.get("sent_train"))
                                         - number(ls.get("env_steps"))))
                    backlog.append((t, number(ls.get("backlog", ls.get("inbox")))))
                next_rss = now + rss_every
            time.sleep(0.2)
        elapsed = time.monotonic() - g.t0
        codes = g.stop(("sim",))          # the robot stops; the learner takes what is left
        # every transition the robot sent (the probe listened from seq 0; no evaluation
        # episodes on the robot, so seq counts training transitions)
        sent = max(g.seqs["transition"], default=-1) + 1
        drained = True
        try:
            g.wait(lambda: int(number(g.latest("learner_status").get("env_steps"), 0))
                   >= sent, drain_s, "the learner to ingest every transition")
        except TimeoutError:
            drained = False
        ls = g.fresh("learner_status")
        es = g.fresh("evaluator_status")
        codes.update(g.stop(("policy", "evaluator", "learner")))
        seqs, counts = g.seqs, g.counts
    dropped = {k: int(number(v, 0)) for k, v in ls.items() if k.startswith("dropped/")}
    start = {n: next((i for i, (t, _) in enumerate(v) if t >= warmup), 0)
             for n, v in rss.items()}
    mem = {n: {"first_mb": round(v[0][1], 1), "after_warmup_mb": round(v[start[n]][1], 1),
               "last_mb": round(v[-1][1], 1), "max_mb": round(max(m for _, m in v), 1),
               "growth_after_warmup_mb": round(v[-1][1] - v[start[n]][1], 1),
               "slope_second_half_mb_per_min": slope_per_min(v), "samples": len(v)}
           for n, v in rss.items()}
    ingested = int(number(ls.get("env_steps"), 0))
    return {
        "duration_s": round(elapsed, 1), "seed": seed, "out": str(out),
        "sim_sent": sent, "robot_steps_per_s": round(sent / elapsed, 2),
        "learner_ingested": ingested, "drained": drained, "not_ingested_at_end": sent - ingested,
        "observation_gaps": gaps(seqs["observation"]),
        "transition_gaps": gaps(seqs["transition"]), "command_gaps": gaps(seqs["command"]),
        "transitions_seen_by_probe": counts["transition"],
        "learner_lost": int(number(ls.get("lost"), 0)), "dropped": dropped,
        "transitions_lost": int(number(ls.get("lost"), 0)) + gaps(seqs["transition"]) + sum(
            v for k, v in dropped.items() if k.startswith("dropped/transition/")),
        "stage": int(number(ls.get("stage"), 0)), "episodes": int(number(ls.get("episode"), 0)),
        "updates": int(number(ls.get("updates"), 0)),
        "forgiven_updates": int(number(ls.get("forgiven_updates"), 0)),
        "utd": number(ls.get("utd")),
        "evaluations": int(number(es.get("evaluations"), 0)),
        "last_eval": number(es.get("eval_return")),
        "not_ingested": series(not_ingested), "learner_backlog": series(backlog),
        "backlog_key": "backlog" if "backlog" in ls else "inbox",
        "rss": mem, "exit_codes": codes,
    }


BACKLOG_SLOPE = 30.0     # transitions/min: 1 % of the 50 Hz stream
RSS_SLOPE = 2.0          # MB/min per node over the second half


def verdicts(r: dict) -> list[str]:
    """The three soak criteria, each with the figure it is judged on."""
    out = [f"transitions lost: {r['transitions_lost']} "
           f"({'ok' if r['transitions_lost'] == 0 else 'FAIL'})"]
    for key in ("not_ingested", "learner_backlog"):
        slope = r[key].get("slope_second_half_per_min")
        ok = slope is not None and slope <= BACKLOG_SLOPE
        out.append(f"{key} bounded: {'ok' if ok else 'FAIL'} (second-half slope "
                   f"{'-' if slope is None else f'{slope:+.1f}'}/min, limit {BACKLOG_SLOPE:g})")
    worst = max(((m["slope_second_half_mb_per_min"] or 0.0, n) for n, m in r["rss"].items()),
                default=(0.0, "-"))
    out.append(f"RSS bounded: {'ok' if worst[0] <= RSS_SLOPE else 'FAIL'} (steepest "
               f"second-half slope {worst[0]:+.2f} MB/min, {worst[1]}; limit {RSS_SLOPE:g})")
    return out


def table(r: dict) -> str:
    lines = [f"real-time soak: {r['duration_s']} s at {r['robot_steps_per_s']} robot steps/s "
             f"(seed {r['seed']}), {r['sim_sent']} transitions sent, {r['episodes']} training "
             f"episodes, stage {r['stage']}, {r['evaluations']} off-robot evaluations "
             f"(last {r['last_eval']:.1f})", "",
             "| node | RSS first MB | after warm-up | last | max | growth | 2nd-half MB/min |",
             "|---|---|---|---|---|---|---|"]
    for n, m in r["rss"].items():
        slope = m["slope_second_half_mb_per_min"]
        lines.append(f"| {n} | {m['first_mb']} | {m['after_warmup_mb']} | {m['last_mb']} | "
                     f"{m['max_mb']} | {m['growth_after_warmup_mb']:+} | "
                     f"{'-' if slope is None else f'{slope:+.2f}'} |")
    lines += ["", "| check | value |", "|---|---|"]
    lines += [f"| verdict | {v} |" for v in verdicts(r)]
    for k in ("transitions_lost", "transition_gaps", "observation_gaps", "command_gaps",
              "learner_lost", "dropped", "sim_sent", "learner_ingested", "drained",
              "not_ingested_at_end", "not_ingested", "learner_backlog", "backlog_key",
              "updates", "forgiven_updates", "utd", "exit_codes"):
        lines.append(f"| {k} | {r[k]} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rss-every", type=float, default=5.0)
    ap.add_argument("--warmup", type=float, default=None,
                    help="RSS growth is counted from here (default: min(60, duration/5))")
    ap.add_argument("--drain-s", type=float, default=60.0)
    ap.add_argument("--evaluator-nice", type=int, default=10)
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "soak_realtime")
    ap.add_argument("--json", type=Path, default=None,
                    help="write the result here (default: OUT/result.json)")
    a = ap.parse_args()
    ensure_netns(__file__)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    warmup = min(60.0, a.duration / 5) if a.warmup is None else a.warmup
    r = soak(a.duration, a.seed, a.out, a.rss_every, warmup, a.drain_s, a.evaluator_nice)
    print(table(r))
    path = a.json or a.out / "result.json"
    path.write_text(json.dumps(r, indent=1, default=str))
    print(f"result: {path}")


if __name__ == "__main__":
    main()
