"""Bad input: every subscribed topic and every learner parameter, from another process.

Each topic gets seeded invalid variants of a valid message (wrong labels, sizes, strides,
offsets, missing/extra dims, short/long/empty/huge data, NaN/Inf, fractions, out-of-range
values and flags), defined from msg_schemas/ alone (tests/reliability.py: each names the rule
it breaks; one the codec accepts fails the test before anything is sent), interleaved with
valid ones where the node's output shows what it accepted. The nodes run as separate
processes; the test is the other side. Counted: what was sent, what each node refused (its
drop counters, cause by cause); asserted: no crash, every invalid message refused for the
contract's cause, nothing invalid in the learner's buffer (its checkpoint), no invalid
parameter accepted.
"""
from __future__ import annotations

import array
import copy
import math
import os
import signal
from collections import Counter

import numpy as np
import pytest
from rclpy.parameter import Parameter

import graph
from probe import Probe
from reliability import (DIMS, MatchedPublisher, Rows, TransitionLink, buffer_matrix,
                         invalid_messages, latest, row_matrix)

from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.networks import Actor
from gtmbmf_ros.core.policy import RemotePolicy
from gtmbmf_ros.wire import WireError, load_schema

pytestmark = pytest.mark.ros
BATCH = 25          # messages in flight at most (reader queues hold 100 / 1000)
REPORT: dict[str, tuple[int, int]] = {}


@pytest.fixture
def probe(ros_env):
    p = Probe(ros_env.domain_id)
    yield p
    p.close()


def dropped(status: dict, topic: str, skip: tuple = ()) -> int:
    return sum(by_cause(status, topic, skip).values())


def by_cause(status: dict, topic: str, skip: tuple = ()) -> dict[str, int]:
    """The node's drop counters for ``topic``: {cause: count}."""
    prefix = f"dropped/{topic}/"
    return {k[len(prefix):]: int(v) for k, v in status.items()
            if k.startswith(prefix) and k[len(prefix):] not in skip}


def causes(bad) -> Counter:
    """What the node must count for these invalid messages (each one's codec cause)."""
    return Counter(b.cause for b in bad)


def send_counted(probe, link, msgs, status_key: str, topic: str, already: int = 0) -> int:
    """Send in batches no larger than the topic's queue depth (a keep_last reader that is
    slow to take them would lose the rest); after each, wait until the node's status counts
    every refusal."""
    done = already
    batch = min(BATCH, link.schema.qos["depth"])
    for i in range(0, len(msgs), batch):
        for m in msgs[i:i + batch]:
            link.pub.publish(m)
        done += len(msgs[i:i + batch])
        latest(probe, status_key, lambda s: dropped(s, topic) >= done, 60,
               f"{topic}: {done} refusals counted")
    return done


def f64(values, labels_sizes):
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    m = Float64MultiArray()
    rem = sum(n for _, n in labels_sizes)
    for lab, n in labels_sizes:
        m.layout.dim.append(MultiArrayDimension(label=lab, size=n, stride=rem))
        rem -= n
    m.data = array.array("d", values)
    return m


# ------------------------------------------------------------------------------ sim
def test_sim_refuses_bad_commands_and_progress(ros_env, probe, tmp_path):
    sim = ros_env.spawn_node("gtmbmf_ros.nodes.sim", graph.ros_args(
        {**graph.FAST, "out_dir": str(tmp_path), "wait_for_learner": False}))
    probe.listen("observation", DIMS)
    probe.listen("transition", DIMS)
    probe.listen("sim_status", status=True)
    cmd = MatchedPublisher(probe, "command")
    prog = MatchedPublisher(probe, "learner_progress")
    cmd.wait_new(0)
    prog.wait_new(0)
    probe.wait_for(lambda: probe.messages("observation"), 60, "the first observation")

    bad_cmd = invalid_messages("command", {"seq": 0, "action": [0.5]}, seed=1, rounds=2)
    # a plain ros2_control command (no layout, act_dim values): the lockstep sim refuses it
    expect_cmd = causes(bad_cmd) + Counter(layout=1)
    bad_cmd = [b.msg for b in bad_cmd] + [f64([0.5], [])]
    bad_prog = invalid_messages("learner_progress", {"ingested": 0, "episode": 0,
                                                     "train_episodes": 0, "train_steps": 0,
                                                     "eval_due": 0}, dims=None, seed=2,
                                rounds=1)
    send_counted(probe, cmd, bad_cmd, "sim_status", "command")
    send_counted(probe, prog, [b.msg for b in bad_prog], "sim_status", "learner_progress")
    assert probe.messages("transition") == [], "an invalid command stepped the sim"

    # node level: a command of absurd magnitude is clipped, a NaN one never reaches physics
    cmd.send({"seq": 0, "action": [1e300]})
    t0 = probe.wait_for(lambda: probe.messages("transition"), 60, "a step")[0]
    assert t0["action"].tolist() == [2.0] and np.isfinite(t0["next_obs"]).all()
    nan = cmd.schema.encode({"seq": 1, "action": [0.0]}, DIMS)
    nan.data[-1] = math.nan
    cmd.pub.publish(nan)
    s = latest(probe, "sim_status", lambda s: dropped(s, "command") == len(bad_cmd) + 1, 60,
               "the NaN command refused")
    assert s["sim_steps"] == "1"
    cmd.send({"seq": 1, "action": [-1e300]})
    t1 = probe.wait_for(lambda: probe.messages("transition")[1:], 60, "a second step")[0]
    assert t1["seq"] == 1 and t1["action"].tolist() == [-2.0]
    assert np.isfinite(t1["next_obs"]).all()
    s = latest(probe, "sim_status", lambda s: s["sim_steps"] == "2", 60, "two steps")
    assert by_cause(s, "command") == expect_cmd + Counter(nonfinite=1)
    assert by_cause(s, "learner_progress") == causes(bad_prog)
    assert s["physics_errors"] == "0" and sim.poll() is None, ros_env.output(sim)
    REPORT["sim/command"] = (len(bad_cmd) + 1, dropped(s, "command"))
    REPORT["sim/learner_progress"] = (len(bad_prog), dropped(s, "learner_progress"))
    print(f"\nsim: {REPORT}")


# ------------------------------------------------------------------------------ policy
def _weights(hidden=(32, 32), version=1, act_dim=1, seed=0, meta_hidden=None):
    import torch
    torch.manual_seed(seed)
    actor = Actor(3, act_dim, list(hidden), np.array([-2.0] * act_dim), np.array([2.0] * act_dim))
    meta = {"obs_dim": 3, "act_dim": act_dim, "hidden": np.array(meta_hidden or hidden),
            "act_low": np.array([-2.0] * act_dim), "act_high": np.array([2.0] * act_dim),
            "noise": 0.1, "random_phase": 0}
    return actor, load_schema("actor_weights").encode(
        {"version": version, "meta": meta,
         "state": {k: v.numpy() for k, v in actor.state_dict().items()}})


def bad_weights() -> list[tuple[str, object]]:
    _, good = _weights()
    out = []

    def variant(kind, edit):
        m = copy.deepcopy(good)
        edit(m)
        out.append((kind, m))
    variant("nan", lambda m: m.data.__setitem__(len(m.data) - 1, math.nan))
    variant("inf", lambda m: m.data.__setitem__(len(m.data) - 2, math.inf))
    variant("shape_label", lambda m: setattr(m.layout.dim[-1], "label",
                                             m.layout.dim[-1].label.split(":")[0] + ":9x9"))
    variant("no_version", lambda m: setattr(m.layout.dim[0], "label", "bogus"))
    variant("stride", lambda m: setattr(m.layout.dim[0], "stride", 7))
    variant("offset", lambda m: setattr(m.layout, "data_offset", 3))
    variant("meta_kind", lambda m: setattr(m.layout.dim[1], "label", "meta/obs_dim:weird"))
    variant("truncated", lambda m: setattr(m, "data", array.array("d", m.data[:-5])))
    variant("empty", lambda m: (setattr(m, "data", array.array("d")),
                                setattr(m.layout, "dim", [])))
    # the rules of msg_schemas/actor_weights.yaml, one broken per variant
    last = len(good.layout.dim) - 1
    tensor = good.layout.dim[last].label.split(":")[0]
    variant("version_negative", lambda m: m.data.__setitem__(0, -1.0))     # version >= 0
    variant("version_frac", lambda m: m.data.__setitem__(0, 1.5))          # integer
    variant("bad_name", lambda m: setattr(m.layout.dim[last], "label",     # [A-Za-z0-9_.]+
                                          "a/b:" + m.layout.dim[last].label.split(":")[1]))
    variant("long_label", lambda m: setattr(m.layout.dim[last], "label",   # max_label_len
                                            "a" * 300 + ":" + str(m.layout.dim[last].size)))
    variant("huge_shape", lambda m: setattr(m.layout.dim[last], "label",   # shape holds size
                                            f"{tensor}:99999999999999999999"))
    variant("meta_frac", lambda m: m.data.__setitem__(1, 3.5))             # obs_dim:int
    variant("duplicate", lambda m: setattr(m.layout.dim[last], "label",
                                           m.layout.dim[last - 1].label))
    out.append(("ndim", f64([1.0, 0.0], [("version", 1), ("t:" + "x".join("1" * 9), 1)])))
    out.append(("no_meta", f64([1.0, 0.0, 0.0], [("version", 1), ("t:2", 2)])))  # actor needs
    out.append(("other_actor", _weights(hidden=(8,), meta_hidden=(32, 32))[1]))  # meta lies
    out.append(("other_env", _weights(act_dim=2)[1]))            # 2 actions, env has 1
    out.append(("segments", f64([1.0] + [0.0] * 2000,
                                [("version", 1)] + [(f"t{i}:2", 2) for i in range(1000)])))
    out.append(("too_large", f64([1.0] + [0.0] * 8_000_001,
                                 [("version", 1), ("t:8000001", 8_000_001)])))
    # each must be refused by the codec or by the policy's actor (RemotePolicy.load), the
    # way the policy node does it; anything else raised would kill the node: a failure here
    for kind, m in out:
        try:
            w = load_schema("actor_weights").decode(m)
            RemotePolicy(np.array([-2.0]), np.array([2.0])).load(w["version"], w["meta"],
                                                                w["state"])
        except (WireError, ValueError, RuntimeError, KeyError):
            continue
        raise AssertionError(f"{kind}: an invalid weights message accepted")
    return out


def test_policy_refuses_bad_observations_and_weights(ros_env, probe, tmp_path):
    policy = ros_env.spawn_node("gtmbmf_ros.nodes.policy", graph.ros_args(
        {**graph.FAST, "out_dir": str(tmp_path)}))
    probe.listen("command", DIMS)
    probe.listen("policy_status", status=True)
    obs = MatchedPublisher(probe, "observation")
    wts = MatchedPublisher(probe, "actor_weights")
    obs.wait_new(0)
    wts.wait_new(0)
    good_obs = {"seq": 0, "episode": 0, "step": 0, "obs": [1.0, 0.0, 0.0], "eval": 1}
    bad_obs = invalid_messages("observation", good_obs, seed=3, rounds=2)
    send_counted(probe, obs, [b.msg for b in bad_obs], "policy_status", "observation")

    bad_w = bad_weights()
    for k, (kind, m) in enumerate(bad_w, 1):   # depth 1: one at a time, each one counted
        wts.pub.publish(m)
        latest(probe, "policy_status", lambda s: dropped(s, "actor_weights") >= k, 60,
               f"weights variant {kind} refused")
    s = probe.messages("policy_status")[-1]
    assert s["weights_version"] == "-1" and s["actions"] == "0", s
    assert probe.messages("command") == []

    actor, good_w = _weights(version=7)
    wts.pub.publish(good_w)
    latest(probe, "policy_status", lambda s: s["weights_version"] == "7", 60, "valid weights")
    obs.send(good_obs)
    c = probe.wait_for(lambda: probe.messages("command"), 60, "a command")[0]
    import torch
    with torch.no_grad():
        assert np.allclose(c["action"], actor(torch.tensor([[1.0, 0.0, 0.0]]))[0].numpy(),
                           atol=1e-6)
    # finite but absurd observations: answered within bounds, or refused; never a crash
    for seq, x in enumerate((1e300, -1e300, 3.5e38), start=1):
        obs.send({**good_obs, "seq": seq, "obs": [x, x, x], "eval": 0})
    obs.send({**good_obs, "seq": 4})
    probe.wait_for(lambda: any(c["seq"] == 4 for c in probe.messages("command")), 60,
                   "the policy still answering")
    assert all(np.isfinite(c["action"]).all() and abs(c["action"][0]) <= 2.0
               for c in probe.messages("command"))
    s = latest(probe, "policy_status", lambda s: int(s["actions"]) >= 2, 60, "status")
    absurd_refused = int(s.get("dropped/observation/nonfinite_action", 0))
    answered = {c["seq"] for c in probe.messages("command")}
    assert len(answered & {1, 2, 3}) + absurd_refused == 3
    assert by_cause(s, "observation", skip=("nonfinite_action",)) == causes(bad_obs)
    assert dropped(s, "actor_weights") == len(bad_w)
    assert policy.poll() is None, ros_env.output(policy)
    REPORT["policy/observation"] = (len(bad_obs), dropped(s, "observation", ("nonfinite_action",)))
    REPORT["policy/actor_weights"] = (len(bad_w), dropped(s, "actor_weights"))
    print(f"\npolicy: {REPORT}; absurd observations answered {sorted(answered & {1, 2, 3})}, "
          f"refused {absurd_refused}")


# ------------------------------------------------------------------------------ learner
def absurd_transitions(rows: Rows) -> list:
    """Valid by the codec (finite), refused by the learner (max_abs_value 1e6)."""
    s = load_schema("transition")
    base = rows.episode_rows(1)[0]
    rows.seq -= 1          # not sent as a valid row: reuse its seq
    rows.episode -= 1
    out = []
    for key, value in (("obs", [1e300, 0, 0]), ("action", [1e20]), ("reward", -1e7),
                       ("next_obs", [0, 3.5e38, 0]), ("obs", [0, 0, -2e6])):
        out.append((f"absurd_{key}", s.encode({**base, key: value}, DIMS)))
    return out


WRONG_TYPE = {"bool": True, "integer": 7, "double": 0.5, "string": "x",
              "byte_array": [b"a"], "bool_array": [True], "integer_array": [1, 2],
              "double_array": [0.5], "string_array": ["a"]}
TYPE_NAMES = {1: "bool", 2: "integer", 3: "double", 4: "string", 5: "byte_array",
              6: "bool_array", 7: "integer_array", 8: "double_array", 9: "string_array"}


def invalid_parameters(descs: dict, values: dict, elsewhere: str) -> list[tuple[str, dict]]:
    """(why, {name: value}) for every learner parameter, each change invalid; paths point
    at ``elsewhere`` (which must never be created)."""
    out = []
    for name, d in descs.items():
        tname = TYPE_NAMES[d.type]
        for other, v in WRONG_TYPE.items():
            if other != tname:
                out.append((f"type {other}", {name: v}))
        if d.read_only:              # a valid value of the right type, still refused
            cur = values.get(name)
            new = {"bool": lambda: not cur if isinstance(cur, bool) else True,
                   "integer": lambda: (cur or 0) + 1, "double": lambda: (cur or 0.0) + 0.5,
                   "bool_array": lambda: [True], "double_array": lambda: [0.5],
                   "string": lambda: elsewhere if name == "out_dir" else f"{cur}x",
                   "integer_array": lambda: [5], "string_array": lambda: [elsewhere]
                   }.get(tname, lambda: None)()
            if new is not None:
                out.append(("read-only", {name: new}))
            continue
        if d.integer_range:
            r = d.integer_range[0]
            out += [("below range", {name: r.from_value - 1})]
            if r.to_value < 2**63 - 1:
                out += [("above range", {name: r.to_value + 1})]
        if d.type == 3:
            out += [("nan", {name: math.nan}), ("inf", {name: math.inf}),
                    ("-inf", {name: -math.inf})]
            if d.floating_point_range:
                r = d.floating_point_range[0]
                out += [("below range", {name: r.from_value - 1.0}),
                        ("above range", {name: r.to_value * 2 + 1.0})]
        if d.type == 4:
            out += [("not a choice", {name: "../../etc"}), ("huge", {name: "y" * 100_000}),
                    ("a path", {name: elsewhere})]
        if d.type == 7:
            out += [("empty", {name: []}), ("zero", {name: [0]}),
                    ("huge", {name: list(range(1, 100_001))})]
    for bad in ("bogus", "horizon_", "learner.horizon", "/learner/horizon", "out_dir/.."):
        out.append(("unknown name", {bad: 1}))
    return out


def get_all(probe, names) -> dict:
    """Values of every parameter that has one (rclpy's get_parameters answers nothing at all
    if one name is declared without a value, e.g. an empty string array: ask one by one)."""
    out = {}
    for n in names:
        out.update(probe.get_params("/learner", [n]))
    return out


def set_each(probe, client, changes: list[dict]):
    """One SetParameters call (non-atomic: one result per parameter, in order)."""
    from rcl_interfaces.srv import SetParameters
    req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                            for c in changes for k, v in c.items()])
    return probe._call(client, req, 60).results


def test_learner_refuses_bad_transitions_and_parameters(ros_env, probe, tmp_path):
    from rcl_interfaces.srv import DescribeParameters, ListParameters, SetParameters
    learner = ros_env.spawn_node("gtmbmf_ros.nodes.learner", graph.ros_args(
        {**graph.FAST, "out_dir": str(tmp_path), "total_steps": 10**9,
         "checkpoint_every": 10**6, "status_period": 0.25, "updates_per_step": 1}))
    probe.listen("learner_status", status=True)
    probe.listen("learner_progress", {})
    link = TransitionLink(probe)
    link.wait_new(0)
    rows = Rows(11)
    valid = []
    template = rows.episode_rows(1)[0]
    rows.seq, rows.episode = 0, 0
    bad = invalid_messages("transition", template, seed=4, rounds=2)
    expect = causes(bad) + Counter(range=5)              # + the 5 absurd ones: max_abs_value
    bad = [b.msg for b in bad] + [m for _, m in absurd_transitions(rows)]
    rng = np.random.default_rng(5)
    order = list(rng.permutation(len(bad)))
    sent_bad = 0
    for _ in range(4):                    # 4 valid 40-step episodes, invalid ones in between
        for r in rows.episode_rows(40):
            while order and rng.random() < 0.45:
                link.pub.publish(bad[order.pop()])
                sent_bad += 1
            link.send(r)
            valid.append(r)
        probe.wait_for(lambda: probe.messages("learner_progress") and probe.messages(
            "learner_progress")[-1]["ingested"] == len(valid), 60, "valid rows ingested")
    for i in order:
        link.pub.publish(bad[i])
        sent_bad += 1
    assert sent_bad == len(bad)
    s = latest(probe, "learner_status", lambda s: dropped(s, "transition") >= len(bad)
               and s["buffer_size"] == str(len(valid)), 60, "every invalid transition refused")
    assert by_cause(s, "transition") == expect, s
    assert (s["lost"], s["broken_episodes"], s["env_steps"]) == ("0", "0", str(len(valid)))
    REPORT["learner/transition"] = (len(bad), dropped(s, "transition"))

    # -- parameters ---------------------------------------------------------------------
    names = probe.call(ListParameters, "/learner/list_parameters",
                       ListParameters.Request()).result.names
    descs = dict(zip(names, probe.call(DescribeParameters, "/learner/describe_parameters",
                                       DescribeParameters.Request(names=names)).descriptors))
    before = get_all(probe, names)
    elsewhere = tmp_path.parent / f"{tmp_path.name}-elsewhere"
    attempts = invalid_parameters(descs, before, str(elsewhere))
    client = probe.node.create_client(SetParameters, "/learner/set_parameters")
    assert client.wait_for_service(timeout_sec=10)
    results = []
    for i in range(0, len(attempts), 40):
        results += set_each(probe, client, [c for _, c in attempts[i:i + 40]])
    assert len(results) == len(attempts)
    accepted = [(why, c) for (why, c), r in zip(attempts, results) if r.successful]
    assert not accepted, accepted[:5]
    assert all(r.reason for r in results), "a refusal without a reason"
    out_dir = [r for (why, c), r in zip(attempts, results)
               if why == "read-only" and "out_dir" in c]
    assert len(out_dir) == 1 and "read-only" in out_dir[0].reason.lower()
    atomic = [{"stage": 3, "horizon": 2}, {"stage": 2, "horizon": 0}, {"stage": 0},
              {"stage": 4}, {"batch_size": 16, "actor_lr": math.nan},
              {"horizon": 1, "out_dir": str(elsewhere)}, {"num_samples": 5, "bogus": 1}]
    for c in atomic:
        r = probe.set_params_atomically("/learner", c)
        assert not r.successful and r.reason, c
    after = get_all(probe, names)
    assert after == before, {k: (before[k], after[k]) for k in names if before[k] != after[k]}
    REPORT["learner/parameters"] = (len(attempts) + len(atomic),
                                    len(results) - len(accepted) + len(atomic))

    # still alive and still obeying valid changes, node-only ones included
    ok = {"weights_every": 3, "status_period": 0.3, "use_sim_time": False,
          "exploration_noise": 0.2, "max_abs_value": 1e5, "plan_sampling": "mixed"}
    ok = {k: v for k, v in ok.items() if k in descs}
    results = set_each(probe, client, [{k: v} for k, v in ok.items()])
    assert all(r.successful for r in results), [r.reason for r in results]
    assert probe.get_params("/learner", list(ok)) == ok
    for r in rows.episode_rows(40):
        link.send(r)
        valid.append(r)
    probe.wait_for(lambda: probe.messages("learner_progress")[-1]["ingested"] == len(valid),
                   60, "training goes on")
    assert learner.poll() is None, ros_env.output(learner)

    # clean stop: the final checkpoint holds exactly the valid rows, every one finite
    os.killpg(learner.pid, signal.SIGINT)
    assert learner.wait(30) == 0, ros_env.output(learner)
    ck = load_checkpoint(tmp_path / "checkpoint.pt")
    buf = buffer_matrix(ck)
    assert np.isfinite(buf).all()
    assert set(np.unique(buf[:, -2:])) <= {0.0, 1.0}
    assert buf.shape[0] == len(valid) and np.array_equal(buf, row_matrix(valid))
    assert not elsewhere.exists(), "the learner wrote outside out_dir"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "checkpoint.pt", "curve.png", "episodes.csv", "evals.csv", "ros_logs"]
    print(f"\nlearner: {REPORT}")
