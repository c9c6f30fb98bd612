"""What a checkpoint must share with the run that resumes it, and the previous format.

Every resume path (the trainer's, the learner node's) goes through the session, so these
checks apply to both: a mismatch is one line naming the file and what differs.
"""
from __future__ import annotations

from pathlib import Path

from .config import Config, to_dict
from .results import read_csv
from .run_dir import SessionError

# the network shapes a checkpoint must share with the run that resumes it (learner: the
# actor's head, SAC's entropy coefficient and its twin critic)
SHAPE_FIELDS = ("learner", "actor_hidden", "critic_hidden", "critic_layer_norm", "model_hidden",
                "termination_head", "twin_critic")
# what a field meant in checkpoints written before it existed
BEFORE_FIELD = {"learner": "ddpg", "critic_layer_norm": False}


def check_compatible(payload: dict, path: Path, cfg: Config, spaces) -> None:
    """Env id, algorithm, learner, network shapes and observation/action sizes must be this
    run's; raises SessionError naming the file and the mismatch."""
    saved = payload["config"]
    mine = to_dict(cfg)
    checks = [("trainer", "env_id"), ("schedule", "algo")] + \
        [("model", n) if n in mine["model"] else ("learn", n) for n in SHAPE_FIELDS]
    for section, name in checks:
        theirs = saved.get(section, {}).get(name, BEFORE_FIELD.get(name))
        if theirs != mine[section][name]:
            raise SessionError(f"{path}: written for {name} {theirs!r}, this run has "
                               f"{mine[section][name]!r}")
    data = payload["agent"]["buffer"]["data"]
    dims = payload.get("env") or {"obs_dim": int(data["obs"].shape[1]),
                                  "act_dim": int(data["action"].shape[1])}
    for name in ("obs_dim", "act_dim"):
        if int(dims[name]) != getattr(spaces, name):
            raise SessionError(f"{path}: written for {name} {int(dims[name])}, this env "
                               f"has {getattr(spaces, name)}")


def from_v1(payload: dict, out: Path, buffer, log) -> dict:
    """The session state of a v1 checkpoint (the trainer's or the learner node's). ``buffer``
    (the resuming agent's) is used to leave out rows v1 saved of an unfinished episode."""
    episodes = int(payload["agent"]["schedule"]["episode"])
    if "progress" in payload:               # the in-process trainer's
        p = payload["progress"]
        return {"episodes": int(p["episode"]), "evals": int(p["evals"]),
                "best_eval": float(p["best_eval"]),
                "sources": {".": {"train_episodes": int(p["episode"]),
                                  "train_steps": int(p["env_steps"]),
                                  "ingested": int(p["env_steps"])}}}
    lp = payload["learner"]                 # the learner node's
    sources = {k: dict(v) for k, v in lp["sources"].items()}
    counted = sum(int(v["train_steps"]) for v in sources.values())
    extra = int(payload["agent"]["counters"]["env_steps"]) - counted
    if extra > 0 and len(sources) == 1:     # v1 could save an unfinished episode's rows
        _drop_last_rows(payload, extra, buffer, log)
        for v in sources.values():
            v["ingested"] = v["train_steps"]
    evals = sum(1 for r in read_csv(out / "evals.csv")
                if r.get("episode", "").isdigit() and int(r["episode"]) <= episodes) \
        if (out / "evals.csv").exists() else 0
    return {"episodes": episodes, "evals": evals,
            "weights_version": int(lp.get("weights_version", 0)), "sources": sources}


def _drop_last_rows(payload: dict, n: int, buf, log) -> None:
    buf.load_state_dict(payload["agent"]["buffer"])
    payload["agent"]["buffer"] = buf.state_dict(exclude=range(buf.added - n, buf.added))
    payload["agent"]["counters"]["env_steps"] -= n
    log.warning(f"the v1 checkpoint held {n} steps of an unfinished episode: left out "
                "(the episode runs again)")
