"""Scale out: N sim+policy pairs, one learner (issue 7).

* the launcher's process plan for ``--pairs N`` / ``pairs:=N`` (no ROS needed);
* a real run (rclpy, loopback-only namespace): ``python -m gtmbmf_ros.launch pairs:=2``
  trains a few episodes; every training transition either sim published reached the replay
  buffer exactly once, in its source's order; per-source bookkeeping; one schedule over
  both sources; weights reach both policies; the inbox stays bounded (back-pressure).
"""
from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
import torch
import yaml

import graph
from probe import Probe
from reliability import source_counts

from gtmbmf_ros import launch
from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.wire.status import as_number

DIMS = {"obs_dim": 3, "act_dim": 1}
SOURCES = ["/env0", "/env1"]


# -- the launcher's plan (pure Python) --------------------------------------------------------
def _param(cmd: list[str], name: str):
    values = [a.split(":=", 1)[1] for a in cmd if a.startswith(f"{name}:=")]
    return yaml.safe_load(values[-1]) if values else None


def _remaps(cmd: list[str]) -> list[str]:
    return [cmd[i + 1] for i, a in enumerate(cmd[:-1]) if a == "-r"]


def test_launcher_plan_for_pairs(tmp_path):
    doc = yaml.safe_load(graph.PARAMS.read_text())
    doc["/sim"] = {"ros__parameters": {"max_lag": 3}}       # node blocks, passed on
    doc["/policy"] = {"ros__parameters": {"explore": False}}
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(doc))
    plan = dict(launch.plan_graph(params, {"out_dir": str(tmp_path), "seed": 3}, 3,
                                  record=True, record_dir=tmp_path / "bags"))
    assert list(plan) == ["recorder/env0", "recorder/env1", "recorder/env2", "learner",
                          "policy/env0", "sim/env0", "policy/env1", "sim/env1",
                          "policy/env2", "sim/env2"]
    assert _param(plan["learner"], "sources") == ["/env0", "/env1", "/env2"]
    assert "__ns:=/env0" not in _remaps(plan["learner"])
    for i, ns in enumerate(["/env0", "/env1", "/env2"]):
        sim, pol, rec = plan[f"sim{ns}"], plan[f"policy{ns}"], plan[f"recorder{ns}"]
        assert _param(sim, "seed") == 3 + i * launch.SEED_STRIDE
        assert _param(pol, "policy_seed") == launch.POLICY_SEED_DEFAULT + i
        assert _param(sim, "max_lag") == 3              # the file's /sim block, passed on
        assert _param(pol, "explore") is False          # the file's /policy block
        assert _param(pol, "seed") is None and _param(pol, "out_dir") is None   # not its own
        assert _param(sim, "wait_for_recorder") is True
        assert _remaps(sim) == [f"__ns:={ns}", f"/clock:={ns}/clock"]
        assert f"__ns:={ns}" in _remaps(pol)
        assert _remaps(rec) == [f"__ns:={ns}", f"/clock:={ns}/clock",
                                "learner_status:=/learner_status"]
        assert _param(rec, "record_dir") == str(tmp_path / "bags" / f"env{i}")
    one = dict(launch.plan_graph(graph.PARAMS, {}, 1))
    assert list(one) == ["learner", "policy", "sim"]
    assert not any("__ns" in a or "seed" in a for cmd in one.values() for a in cmd)


def test_launcher_pairs_arguments():
    assert launch.parse_args([]).pairs == 1
    assert launch.parse_args(["pairs:=4", "record:=true"]).pairs == 4
    assert launch.parse_args(["--pairs", "3"]).pairs == 3
    for bad in (["pairs:=0"], ["pairs:=x"], ["--pairs", "2", "pairs:=3"],
                [f"pairs:={launch.MAX_PAIRS + 1}"], ["pair:=2"]):
        with pytest.raises(SystemExit):
            launch.parse_args(bad)


# -- two pairs over real rclpy ----------------------------------------------------------------
# the learner's cost pinned here, whatever the params file says (it is being tuned)
LIGHT = {"updates_per_step": 1, "model_updates_per_step": 1, "num_samples": 8}
SCALE = {**graph.FAST, **LIGHT, "total_steps": 400, "eval_every": 2, "eval_episodes": 1}


@pytest.mark.ros
def test_two_pairs_one_learner(ros_env, tmp_path):
    probe = Probe(ros_env.domain_id, name="recorder")   # the sims wait for it (no missed seq)
    try:
        for ns in SOURCES:
            probe.listen("transition", DIMS, topic=f"{ns}/transition")
            probe.hold_sim(ns)
            probe.listen("policy_status", topic=f"{ns}/policy_status", status=True)
            probe.listen("sim_status", topic=f"{ns}/sim_status", status=True)
        probe.listen("learner_status", topic="/learner_status", status=True)
        args = ["--params-file", graph.PARAMS, "--out", tmp_path, "pairs:=2",
                "--set", "wait_for_recorder=true"]
        for k, v in SCALE.items():
            args += ["--set", f"{k}={launch.ros_value(v)}"]
        proc = ros_env.spawn_node("gtmbmf_ros.launch", args)
        assert proc.wait(300) == 0, ros_env.all_output()
        # the probe's executor can lag the run on a loaded machine: wait for what each sim
        # sent (training steps + two 200-step evaluation episodes) before reading it
        want = SCALE["total_steps"] + 2 * 200
        probe.wait_for(lambda: all(len(probe.messages(f"{ns}/transition")) >= want
                                   for ns in SOURCES), 60,
                       f"the probe to hold {want} transitions of each source",
                       seen=lambda: {ns: len(probe.messages(f"{ns}/transition"))
                                     for ns in SOURCES})
        sent = {ns: probe.messages(f"{ns}/transition") for ns in SOURCES}
        policy = {ns: probe.messages(f"{ns}/policy_status") for ns in SOURCES}
        sims = {ns: probe.messages(f"{ns}/sim_status") for ns in SOURCES}
        status = probe.messages("/learner_status")
    finally:
        probe.close()

    train = {}
    for ns in SOURCES:
        seqs = [t["seq"] for t in sent[ns]]
        assert seqs == list(range(len(seqs))), f"probe missed {ns} messages"
        train[ns] = [t for t in sent[ns] if not t["eval"]]
        assert len(train[ns]) == SCALE["total_steps"], ns
        assert sum(t["eval"] for t in sent[ns]) == 2 * 200, ns   # eval blocks at 0 and 2 eps
    # the two sims run different episodes (seed + i * SEED_STRIDE)
    assert not np.allclose(train["/env0"][0]["obs"], train["/env1"][0]["obs"])

    # every training transition of every source in the buffer exactly once, in source order
    ckpt = load_checkpoint(tmp_path / "checkpoint.pt")
    buf = ckpt["agent"]["buffer"]["data"]
    rows = torch.cat([buf["obs"], buf["action"], buf["reward"].reshape(-1, 1),
                      buf["next_obs"]], 1).numpy()
    key = {}
    for ns in SOURCES:
        for i, t in enumerate(train[ns]):
            r = np.concatenate([t["obs"], t["action"], [t["reward"]], t["next_obs"]])
            k = r.astype(np.float32).tobytes()
            assert k not in key, "two sent transitions look identical"
            key[k] = (ns, i)
    hits = [key.get(r.tobytes()) for r in rows]
    assert None not in hits, "a buffer row no sim sent"
    assert Counter(hits) == Counter(key.values()), "not every transition exactly once"
    for ns in SOURCES:
        order = [i for s, i in hits if s == ns]
        assert order == list(range(len(train[ns]))), f"{ns} out of order in the buffer"
    assert len(rows) == 2 * SCALE["total_steps"]
    assert int(buf["truncated"].sum()) == 4                  # four 200-step episodes

    # per-source bookkeeping
    assert source_counts(ckpt) == {
        ns: {"train_episodes": 2, "train_steps": 400, "ingested": 400} for ns in SOURCES}
    rows_ep = read_csv(tmp_path / "episodes.csv")
    assert Counter(r["source"] for r in rows_ep) == {ns: 2 for ns in SOURCES}
    assert all(int(r["length"]) == 200 for r in rows_ep)
    steps = [int(r["env_steps"]) for r in rows_ep]
    assert steps == sorted(steps) and steps[-1] == 800
    # one schedule counts the finished training episodes of both sources, in arrival order
    # (stage, H) each finished episode (whichever source) ran at, (E_p 1, H 2, E_rd 1): the
    # first one ends stage 1, the third runs at H 1, the fourth in stage 3
    assert [(int(r["stage"]), int(r["horizon"])) for r in rows_ep] == [(1, 2), (2, 2), (2, 1),
                                                                       (3, 0)]
    assert [int(r["episode"]) for r in rows_ep] == [0, 1, 2, 3]
    evals = read_csv(tmp_path / "evals.csv")
    assert Counter(r["source"] for r in evals) == {ns: 2 for ns in SOURCES}

    # weights reached both policies (transient-local: both got the first and later ones)
    for ns in SOURCES:
        versions = [int(s["weights_version"]) for s in policy[ns]]
        assert versions and versions[-1] > 1 and versions == sorted(versions), (ns, versions)

    # back-pressure per source: no sim ever more than max_lag + 1 training transitions ahead
    for ns in SOURCES:
        lags = [int(s["sent_train"]) - int(s["ingested"]) for s in sims[ns]]
        assert lags and max(lags) <= 1 + 1, (ns, lags)
        assert all(int(s["resyncs"]) == 0 for s in sims[ns]), ns
    # learner status: per-source counters, no loss, bounded inbox: N * (max_lag + 1) training
    # transitions, plus evaluation transitions (not held back: they cost no update), at most
    # one 200-step evaluation episode per source here
    assert status, "no learner_status"
    for ns in SOURCES:
        seen = [as_number(s[f"ingested{ns}"]) for s in status]
        assert seen == sorted(seen) and 0 < seen[-1] <= 400, (ns, seen)
    assert all(int(s["lost"]) == 0 and int(s["broken_episodes"]) == 0 for s in status)
    inbox = max(int(s["inbox"]) for s in status)
    assert inbox <= 2 * (1 + 1) + 2 * 200, inbox
