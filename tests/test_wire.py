"""Wire codec: schemas load, round trips, every malformed case -> WireError(cause), drops."""
from __future__ import annotations

import array
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml

from gtmbmf_ros.wire import (CAUSES, DropCounter, QosSpec, SchemaError, WireError, decode_status,
                             decode_weights, encode_status, encode_weights, load_schema,
                             read_schema, schema_dir, schema_names)

DIMS = {"obs_dim": 3, "act_dim": 1}
ALL = ["actor_weights", "clock", "command", "episode", "evaluation", "evaluator_status",
       "joint_states", "learner_progress", "learner_status", "observation", "policy_status",
       "reward", "sim_reset", "sim_status", "transition"]


def need_msgs():
    pytest.importorskip("std_msgs.msg", reason="std_msgs (ROS message wheels) not installed")


def transition_values(**over):
    v = dict(seq=5, episode=1, step=2, obs=np.array([0.1, -0.2, 0.3]), action=np.array([0.5]),
             reward=-1.25, next_obs=np.array([0.0, 1.0, -8.0]), terminated=0, truncated=1,
             eval=0)
    v.update(over)
    return v


# ----------------------------------------------------------------------------- schemas
def test_every_schema_loads_and_is_complete():
    assert schema_names() == ALL
    for name in ALL:
        s = load_schema(name)
        assert s.type.count("/") == 2
        assert s.publisher and s.units is not None and s.doc
        if not s.is_service:
            q = s.qos
            assert q["reliability"] in ("reliable", "best_effort")
            assert q["durability"] in ("volatile", "transient_local")
            assert q["history"] in ("keep_last", "keep_all") and q["depth"] >= 1
            assert s.subscribers
        if s.type == "std_msgs/msg/Float64MultiArray":
            assert s.segments and all(seg.units is not None and seg.doc for seg in s.segments)
    assert load_schema("observation") is load_schema("observation")  # cached
    assert load_schema("sim/reset").topic == "sim/reset"
    # relative names (so __ns:=/robot1 moves them), except the ROS-mandated /clock
    assert [load_schema(n).topic.startswith("/") for n in ALL] == [n == "clock" for n in ALL]


def test_schema_contract_details():
    tr = load_schema("transition")
    assert tr.labels == ("seq", "episode", "step", "obs", "action", "reward", "next_obs",
                         "terminated", "truncated", "eval")
    assert tr.qos["reliability"] == "reliable" and tr.qos["depth"] >= 1000
    aw = load_schema("actor_weights")
    assert aw.qos == {"reliability": "reliable", "durability": "transient_local",
                      "history": "keep_last", "depth": 1}
    assert load_schema("observation").labels == ("seq", "episode", "step", "obs", "eval")
    assert load_schema("command").labels == ("seq", "action")
    assert tr.sizes(DIMS)["obs"] == 3 and tr.total_size(DIMS) == 14


def test_learner_progress_carries_the_sources_budget():
    need_msgs()
    s = load_schema("learner_progress")
    assert s.labels == ("ingested", "episode", "train_episodes", "train_steps", "eval_due")
    v = {"ingested": 1234, "episode": 7, "train_episodes": 6, "train_steps": 1234,
         "eval_due": 1}
    assert s.decode(s.encode(v)) == v
    for bad, cause in (({"eval_due": 2}, "range"), ({"train_steps": -1}, "range"),
                       ({"train_episodes": 1.5}, "integer")):
        with pytest.raises(WireError) as e:
            s.encode({**v, **bad})
        assert e.value.cause == cause
    with pytest.raises(WireError) as e:       # the old two-segment message is refused
        msg = s.encode(v)
        msg.layout.dim = msg.layout.dim[:2]
        s.decode(msg)
    assert e.value.cause == "layout"


def test_wire_imports_without_rclpy():
    code = ("import sys; import gtmbmf_ros.wire as w; w.load_schema('transition').sizes("
            "{'obs_dim': 3, 'act_dim': 1}); w.DropCounter().drop('x', 'size');"
            "bad = [m for m in ('rclpy', 'std_msgs') if m in sys.modules]; print(bad);"
            "sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_qos_profile():
    pytest.importorskip("rclpy.qos")
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    q = load_schema("actor_weights").qos_profile()
    assert q.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert q.reliability == ReliabilityPolicy.RELIABLE
    assert q.history == HistoryPolicy.KEEP_LAST and q.depth == 1
    assert load_schema("transition").qos_profile().depth == 1000
    assert load_schema("sim_reset").qos_profile() is not None


def test_qos_translations():
    pytest.importorskip("rclpy.qos")
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability, QosTime

    from gtmbmf_ros.wire.qos import rosbags_qos_from_rclpy

    spec = load_schema("transition").qos_spec
    assert spec == QosSpec("reliable", "volatile", "keep_last", 1000)
    assert load_schema("actor_weights").qos_spec.latched and not spec.latched
    assert load_schema("sim_reset").qos_spec is None
    assert spec.deeper(100) == spec and spec.deeper(5000).depth == 5000
    p = QosSpec("best_effort", "transient_local", "keep_all", 3).to_rclpy()
    assert (p.reliability, p.durability, p.history, p.depth) == (
        ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.TRANSIENT_LOCAL, HistoryPolicy.KEEP_ALL, 3)
    b = load_schema("actor_weights").qos_spec.to_rosbags()
    assert (b.reliability, b.durability, b.history, b.depth) == (
        QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, QosHistory.KEEP_LAST, 1)
    assert b.deadline == b.lifespan == QosTime(9223372036, 854775807)   # rosbag2's "infinite"
    # what the graph reports for a publisher -> what a bag records as offered
    g = rosbags_qos_from_rclpy(load_schema("actor_weights").qos_profile())
    assert (g.reliability, g.durability, g.history, g.depth) == (
        QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, QosHistory.KEEP_LAST, 1)
    for bad in ({"reliability": "reliabel"}, {"durability": "latched"}, {"depth": 0},
                {"depth": "10"}, {"history": "keep_first"}, {"depht": 10}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            QosSpec.from_dict(bad)
    with pytest.raises(ValueError, match="missing key 'durability'"):
        QosSpec.from_dict({"reliability": "reliable"}, required=("reliability", "durability"))


# ----------------------------------------------------------------------------- strict files
def _raw(name):
    return yaml.safe_load((schema_dir() / f"{name}.yaml").read_text())


def _seg(raw, label):
    return next(s for s in raw["segments"] if s["label"] == label)


# (schema, mutation of its parsed YAML, the key path the error must name)
BAD_SCHEMAS = [
    # unknown keys, at every level the loader reads
    ("transition", lambda r: _seg(r, "obs")["validation"].update(finit=True),
     "segments[3].validation.finit"),
    ("transition", lambda r: r.update(topc="transition"), "topc"),
    ("transition", lambda r: r["qos"].update(depht=5), "qos.depht"),
    ("transition", lambda r: _seg(r, "seq").update(unit="count"), "segments[0].unit"),
    ("actor_weights", lambda r: r["limits"].update(max_totl=5), "limits.max_totl"),
    ("learner_status", lambda r: r["keys"][0].update(dco="x"), "keys[0].dco"),
    ("sim_reset", lambda r: r.update(subscribers=["learner"]), "subscribers"),  # topic key
    # known keys with a wrong type or value
    ("transition", lambda r: _seg(r, "obs")["validation"].update(finite="yes"),
     "segments[3].validation.finite"),
    ("transition", lambda r: _seg(r, "seq")["validation"].update(min=True),
     "segments[0].validation.min"),
    ("transition", lambda r: _seg(r, "terminated")["validation"].update(one_of=[0, "1"]),
     "segments[7].validation.one_of"),
    ("transition", lambda r: _seg(r, "seq")["validation"].update(min=5, max=1),
     "segments[0].validation"),
    ("transition", lambda r: _seg(r, "seq").update(size=1.5), "segments[0].size"),
    ("transition", lambda r: _seg(r, "episode").update(label="seq"), "segments[1].label"),
    ("transition", lambda r: _seg(r, "obs").update(validation=["finite"]),
     "segments[3].validation"),
    ("transition", lambda r: r.update(segments={"label": "seq"}), "segments"),
    ("transition", lambda r: r["qos"].update(depth="1000"), "qos.depth"),
    ("transition", lambda r: r["qos"].update(reliability="reliabel"), "qos.reliability"),
    ("transition", lambda r: r["qos"].pop("durability"), "qos.durability"),
    ("transition", lambda r: r.update(subscribers="learner"), "subscribers"),
    ("transition", lambda r: r.update(codec="json"), "codec"),
    ("transition", lambda r: r.update(type="std_msgs/Float64MultiArray"), "type"),
    ("transition", lambda r: r.pop("type"), "type"),
    ("command", lambda r: r.update(plain_fallback="actoin"), "plain_fallback"),
    ("sim_reset", lambda r: r.update(qos={"reliability": "reliable"}), "qos"),
]


@pytest.mark.parametrize("name,mutate,key", BAD_SCHEMAS,
                         ids=[f"{n}:{k}" for n, _, k in BAD_SCHEMAS])
def test_schema_file_errors_name_the_file_and_the_key(tmp_path, name, mutate, key):
    raw = _raw(name)
    read_schema(_dump(tmp_path, name, raw))          # the unmodified file is fine
    mutate(raw)
    path = _dump(tmp_path, name, raw)
    with pytest.raises(SchemaError) as e:
        read_schema(path)
    assert (e.value.file, e.value.key) == (str(path), key), str(e.value)
    assert str(e.value).startswith(f"{path}: {key}: "), str(e.value)


def _dump(tmp_path, name, raw):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


@pytest.fixture
def schema_copy(tmp_path, monkeypatch):
    """A copy of msg_schemas that load_schema reads (cache cleared around the test)."""
    d = tmp_path / "msg_schemas"
    shutil.copytree(schema_dir(), d)
    monkeypatch.setenv("GTMBMF_MSG_SCHEMAS", str(d))
    load_schema.cache_clear()
    yield d
    load_schema.cache_clear()


@pytest.mark.parametrize("old,new,key", [
    # the typo of the issue, as a user would make it
    ("{label: obs, size: obs_dim, units: env-defined, doc: Observation s before the step., "
     "validation: {finite: true}}",
     "{label: obs, size: obs_dim, units: env-defined, doc: Observation s before the step., "
     "validation: {finit: true}}", "segments[3].validation.finit"),
    # an unquoted comma in a flow mapping starts a new key (found in two shipped files)
    ('doc: "Episode index, 0-based."', "doc: Episode index, 0-based.", "segments[1].0-based."),
])
def test_load_schema_refuses_a_typo(schema_copy, old, new, key):
    path = schema_copy / "transition.yaml"
    text = path.read_text()
    assert text.count(old) == 1
    path.write_text(text.replace(old, new))
    with pytest.raises(SchemaError) as e:
        load_schema("transition")
    assert e.value.file == str(path) and e.value.key == key
    assert str(path) in str(e.value) and key in str(e.value)
    assert load_schema("observation").labels[0] == "seq"     # the other files still load


def test_load_schema_refuses_a_duplicate_key(schema_copy):
    path = schema_copy / "transition.yaml"
    text = path.read_text()
    path.write_text(text.replace("validation: {finite: true}}",
                                 "validation: {finite: true, finite: false}}", 1))
    with pytest.raises(SchemaError, match=r"transition\.yaml.*duplicate key 'finite'"):
        load_schema("transition")


# ----------------------------------------------------------------------------- round trips
def test_transition_round_trip_and_layout_convention():
    need_msgs()
    s = load_schema("transition")
    v = transition_values()
    m = s.encode(v, DIMS)
    assert isinstance(m.data, array.array) and len(m.data) == 14
    assert [(d.label, d.size, d.stride) for d in m.layout.dim] == [
        ("seq", 1, 14), ("episode", 1, 13), ("step", 1, 12), ("obs", 3, 11), ("action", 1, 8),
        ("reward", 1, 7), ("next_obs", 3, 6), ("terminated", 1, 3), ("truncated", 1, 2),
        ("eval", 1, 1)]
    d = s.decode(m, DIMS)
    assert d["seq"] == 5 and isinstance(d["seq"], int) and d["terminated"] == 0
    assert isinstance(d["truncated"], int) and d["truncated"] == 1
    assert d["reward"] == -1.25 and isinstance(d["reward"], float)
    for k in ("obs", "action", "next_obs"):
        np.testing.assert_array_equal(d[k], v[k])
        assert d[k].dtype == np.float64
    d["obs"][0] = 99.0  # decoded arrays own their memory
    assert m.data[3] == 0.1


@pytest.mark.parametrize("name,vals", [
    ("observation", dict(seq=0, episode=0, step=0, obs=[1.0, 0.0, -3.0], eval=0)),
    ("command", dict(seq=7, action=[-2.0])),
    ("episode", {"episode": 3, "return": -123.5, "length": 200, "eval": 1,
                 "terminated": 0, "truncated": 1}),
])
def test_round_trips(name, vals):
    need_msgs()
    s = load_schema(name)
    d = s.decode(s.encode(vals, DIMS), DIMS)
    assert set(d) == set(vals)
    for k, v in vals.items():
        np.testing.assert_array_equal(np.asarray(d[k]).reshape(-1), np.asarray(v, float).reshape(-1))


def test_other_dims_and_received_message_copy():
    need_msgs()
    from std_msgs.msg import Float64MultiArray

    s = load_schema("observation")
    dims = {"obs_dim": 17, "act_dim": 6}
    obs = np.random.default_rng(0).normal(size=17)
    m = s.encode(dict(seq=1, episode=0, step=3, obs=obs, eval=1), dims)
    # a message rebuilt like the rmw does on receive (fresh objects, array('d') data)
    m2 = Float64MultiArray(layout=m.layout, data=array.array("d", m.data))
    np.testing.assert_array_equal(s.decode(m2, dims)["obs"], obs)
    with pytest.raises(WireError) as e:  # dims disagree with the sender
        s.decode(m, DIMS)
    assert e.value.cause == "size"


def test_reward_float64():
    need_msgs()
    s = load_schema("reward")
    assert s.decode(s.encode({"data": -0.5}))["data"] == -0.5
    from std_msgs.msg import Float64

    with pytest.raises(WireError) as e:
        s.decode(Float64(data=float("nan")))
    assert e.value.cause == "nonfinite"


def test_plain_forward_command_only_when_allowed():
    need_msgs()
    from std_msgs.msg import Float64MultiArray

    s = load_schema("command")
    plain = Float64MultiArray(data=[0.75])  # what a ros2_control forward command looks like
    assert s.decode(plain, DIMS, allow_plain=True) == {"action": pytest.approx(np.array([0.75]))}
    with pytest.raises(WireError) as e:  # lockstep needs seq
        s.decode(plain, DIMS)
    assert e.value.cause == "layout"
    with pytest.raises(WireError) as e:
        s.decode(Float64MultiArray(data=[0.1, 0.2]), DIMS, allow_plain=True)
    assert e.value.cause == "size"
    with pytest.raises(WireError) as e:
        s.decode(Float64MultiArray(data=[float("inf")]), DIMS, allow_plain=True)
    assert e.value.cause == "nonfinite"
    # a full message still decodes with allow_plain
    assert s.decode(s.encode(dict(seq=3, action=[0.1]), DIMS), DIMS, allow_plain=True)["seq"] == 3


# ----------------------------------------------------------------------------- malformed
def _tampered(fn):
    need_msgs()
    s = load_schema("transition")
    m = s.encode(transition_values(), DIMS)
    fn(m)
    with pytest.raises(WireError) as e:
        s.decode(m, DIMS)
    return e.value


def _set(m, i, value):
    m.data[i] = value


@pytest.mark.parametrize("mutate,cause", [
    (lambda m: setattr(m.layout.dim[3], "label", "observation"), "layout"),     # wrong label
    (lambda m: m.layout.dim.pop(), "layout"),                                   # missing segment
    (lambda m: setattr(m.layout.dim[1], "stride", 99), "layout"),               # wrong stride
    (lambda m: setattr(m.layout, "data_offset", 1), "layout"),
    (lambda m: setattr(m.layout.dim[3], "size", 4), "size"),                    # wrong size
    (lambda m: m.data.append(0.0), "size"),                                     # extra value
    (lambda m: m.data.pop(), "size"),
    (lambda m: setattr(m, "data", array.array("d", bytes(8 * 10 ** 6))), "size"),  # huge
    (lambda m: _set(m, 4, float("nan")), "nonfinite"),                          # NaN in obs
    (lambda m: _set(m, 7, float("inf")), "nonfinite"),                          # Inf reward
    (lambda m: _set(m, 10, -float("inf")), "nonfinite"),                        # Inf next_obs
    (lambda m: _set(m, 0, 2.5), "integer"),                                     # seq not int
    (lambda m: _set(m, 1, -1.0), "range"),                                      # negative episode
    (lambda m: _set(m, 11, 2.0), "range"),                                      # flag 2
    (lambda m: _set(m, 13, 0.5), "range"),                                      # eval 0.5
    (lambda m: _set(m, 12, float("nan")), "nonfinite"),                         # NaN flag
])
def test_malformed_transition(mutate, cause):
    err = _tampered(mutate)
    assert err.cause == cause, str(err)
    assert err.cause in CAUSES and str(err).startswith(cause)


def test_wrong_type():
    need_msgs()
    from std_msgs.msg import Float32MultiArray, Float64, String

    s = load_schema("observation")
    for bad in (String(data="x"), Float64(data=1.0), Float32MultiArray(), None, [1.0, 2.0]):
        with pytest.raises(WireError) as e:
            s.decode(bad, DIMS)
        assert e.value.cause == "type"


def test_encode_rejects_bad_values():
    need_msgs()
    s = load_schema("transition")
    for over, cause in ((dict(obs=[1.0, 2.0]), "size"), (dict(obs=[np.nan, 0, 0]), "nonfinite"),
                        (dict(terminated=3), "range"), (dict(seq=-1), "range")):
        with pytest.raises(WireError) as e:
            s.encode(transition_values(**over), DIMS)
        assert e.value.cause == cause
    v = transition_values()
    del v["reward"]
    with pytest.raises(WireError) as e:
        s.encode(v, DIMS)
    assert e.value.cause == "missing"
    with pytest.raises(KeyError):  # dims must name every symbolic size
        s.encode(transition_values(), {"obs_dim": 3})


# ----------------------------------------------------------------------------- weights
def actor_state(rng=np.random.default_rng(1)):
    return {"net.0.weight": rng.normal(size=(64, 3)), "net.0.bias": rng.normal(size=64),
            "net.2.weight": rng.normal(size=(1, 64)), "net.2.bias": rng.normal(size=1),
            "log_std": np.array(0.25)}


META = {"obs_dim": 3, "act_dim": 1, "hidden": [64], "act_low": np.array([-2.0]),
        "act_high": np.array([2.0]), "tau": 0.005}


def test_weights_round_trip():
    need_msgs()
    st = actor_state()
    m = encode_weights(st, 12, META)
    labels = [d.label for d in m.layout.dim]
    assert labels[0] == "version" and "net.0.weight:64x3" in labels and "log_std:" in labels
    assert "meta/hidden:ivec" in labels and "meta/obs_dim:int" in labels
    assert m.layout.dim[0].stride == len(m.data)
    version, meta, state = decode_weights(m, required_meta=("obs_dim", "act_dim", "hidden"))
    assert version == 12
    assert meta["obs_dim"] == 3 and meta["hidden"] == (64,) and meta["tau"] == 0.005
    np.testing.assert_array_equal(meta["act_low"], [-2.0])
    assert list(state) == list(st)
    for k in st:
        assert state[k].shape == np.shape(st[k])
        np.testing.assert_array_equal(state[k], st[k])
    # the schema delegates to the same codec
    d = load_schema("actor_weights").decode(load_schema("actor_weights").encode(
        {"version": 1, "meta": META, "state": st}))
    assert d["version"] == 1 and d["state"]["net.0.weight"].shape == (64, 3)


def test_weights_from_torch():
    need_msgs()
    import torch                       # a core dependency: never a reason to skip
    lin = torch.nn.Linear(3, 4)
    _, _, state = decode_weights(encode_weights(lin.state_dict(), 0, {}))
    lin2 = torch.nn.Linear(3, 4)
    lin2.load_state_dict({k: torch.from_numpy(v).float() for k, v in state.items()})
    assert torch.equal(lin.weight, lin2.weight)


def _bad_weights(fn, **kw):
    need_msgs()
    m = encode_weights(actor_state(), 3, META)
    fn(m)
    with pytest.raises(WireError) as e:
        decode_weights(m, **kw)
    return e.value.cause


def _dim(m, label):
    return next(d for d in m.layout.dim if d.label == label)


@pytest.mark.parametrize("mutate,cause", [
    (lambda m: setattr(_dim(m, "net.0.weight:64x3"), "label", "net.0.weight:64x4"), "shape"),
    (lambda m: setattr(_dim(m, "net.0.weight:64x3"), "label", "net.0.weight"), "layout"),
    (lambda m: setattr(_dim(m, "net.0.weight:64x3"), "label", "bad name!:64x3"), "layout"),
    (lambda m: setattr(_dim(m, "net.0.bias:64"), "label", "net.0.weight:64"), "layout"),  # dup
    (lambda m: setattr(_dim(m, "meta/hidden:ivec"), "label", "meta/hidden:blob"), "layout"),
    (lambda m: setattr(m.layout.dim[0], "label", "v"), "layout"),
    (lambda m: m.layout.dim.pop(), "size"),
    (lambda m: m.data.append(1.0), "size"),
    (lambda m: setattr(_dim(m, "net.0.bias:64"), "stride", 1), "layout"),
    (lambda m: _set(m, len(m.data) - 1, float("nan")), "nonfinite"),
    (lambda m: _set(m, 20, float("inf")), "nonfinite"),
    (lambda m: _set(m, 0, 1.5), "integer"),
    (lambda m: _set(m, 0, -1.0), "range"),
    (lambda m: _set(m, 1, 3.5), "integer"),            # meta obs_dim not integral
    (lambda m: _set(m, 1, 0.0), "range"),              # obs_dim 0
    (lambda m: _set(m, 4, 3.0), "range"),              # act_low > act_high
])
def test_malformed_weights(mutate, cause):
    assert _bad_weights(mutate) == cause


def test_weights_caps_and_required_meta():
    need_msgs()
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    assert _bad_weights(lambda m: None, limits={"max_total": 100}) == "too_large"
    assert _bad_weights(lambda m: None, limits={"max_segments": 4}) == "too_large"
    assert _bad_weights(lambda m: None, required_meta=("obs_dim", "nope")) == "layout"
    huge = Float64MultiArray(data=array.array("d", bytes(8 * 9_000_000)))
    huge.layout.dim = [MultiArrayDimension(label="version", size=1, stride=9_000_000)]
    with pytest.raises(WireError) as e:
        decode_weights(huge)
    assert e.value.cause == "too_large"
    with pytest.raises(WireError) as e:
        decode_weights("not a message")
    assert e.value.cause == "type"
    with pytest.raises(WireError) as e:
        encode_weights({"w": np.array([np.nan])}, 0, {})
    assert e.value.cause == "nonfinite"
    with pytest.raises(WireError) as e:
        encode_weights({"w": np.ones(200)}, 0, {}, limits={"max_total": 100})
    assert e.value.cause == "too_large"


# ----------------------------------------------------------------------------- drops / status
def test_drop_counter_logs_once_per_cause():
    logged = []
    dc = DropCounter(log=logged.append)
    for _ in range(5):
        dc.drop("observation", WireError("size", "len 3, expected 6"))
    dc.drop("observation", "nonfinite")
    dc.drop("transition", "size")
    assert dc.drop("observation", "nonfinite") == 2
    assert len(logged) == 3 and "size" in logged[0] and "len 3, expected 6" in logged[0]
    assert dc.as_dict() == {"dropped/observation/nonfinite": 2, "dropped/observation/size": 5,
                            "dropped/transition/size": 1}
    assert dc.total == 8 and dc.count("observation") == 7 and dc.count(cause="size") == 6
    DropCounter().drop("x", "size")  # no log function is fine


def test_status_round_trip():
    pytest.importorskip("diagnostic_msgs.msg")
    dc = DropCounter()
    dc.drop("transition", "size")
    vals = {"stage": "model", "horizon": 5, "e_rd": 0.125, "episode": 3, "buffer_size": 600,
            "loss/model": 1e-3, "eval_return": float("nan"), "weights_version": 4,
            **dc.as_dict()}
    msg = encode_status(vals, name="/learner", level=1, message="drops")
    out = decode_status(msg)
    assert out["stage"] == "model" and float(out["e_rd"]) == 0.125
    assert out["dropped/transition/size"] == "1" and out["eval_return"] == "nan"
    assert msg.status[0].level == b"\x01"


def test_codec_uses_the_buffer_fast_path():
    """Structural guard against per-element loops (timings live in bench/wire_codec.py)."""
    need_msgs()
    s = load_schema("observation")
    dims = {"obs_dim": 10_000, "act_dim": 1}
    obs = np.arange(10_000, dtype=float)
    m = s.encode(dict(seq=1, episode=0, step=0, obs=obs, eval=0), dims)
    assert isinstance(m.data, array.array) and m.data.typecode == "d"
    np.testing.assert_array_equal(s.decode(m, dims)["obs"], obs)
