"""The fuzz tests' invalid messages (tests/reliability.py), in-process against the wire codec.

The set is defined from msg_schemas/ alone; here: every variant is refused, with a cause
msg_schemas/README.md gives for the rule it breaks, on every Float64MultiArray topic and for
several seeds; the set is what the contract makes it (stated literally for `transition`); and
a codec that lost a rule, or names the wrong cause, makes ``invalid_messages`` fail instead of
shrinking the set.
"""
from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from reliability import DIMS, contract, invalid_messages

from gtmbmf_ros.wire import WireError, load_schema, schema_names

pytest.importorskip("std_msgs.msg", reason="std_msgs (ROS message wheels) not installed")

VALID = {
    "observation": ({"seq": 3, "episode": 1, "step": 2, "obs": [1.0, 0.0, -0.5], "eval": 1},
                    DIMS),
    "command": ({"seq": 7, "action": [0.5]}, DIMS),
    "transition": ({"seq": 5, "episode": 1, "step": 2, "obs": [0.1, -0.2, 0.3],
                    "action": [0.5], "reward": -1.25, "next_obs": [0.0, 1.0, -8.0],
                    "terminated": 0, "truncated": 1, "eval": 0}, DIMS),
    "episode": ({"episode": 2, "return": -10.5, "length": 200, "eval": 0, "terminated": 0,
                 "truncated": 1}, None),
    "learner_progress": ({"ingested": 40, "episode": 1, "train_episodes": 1,
                          "train_steps": 40, "eval_due": 1}, None),
    "evaluation": ({"eval": 3, "weights_version": 12, "robot_steps": 900, "env_steps": -1,
                    "episode": 4, "eval_return": -180.5, "eval_std": 12.25, "episodes": 5},
                   None),
}
STRUCTURE = ["label", "long_label", "label_order", "dim_size", "huge_layout", "dim_size_only",
             "stride", "offset", "dim_missing", "dim_extra", "data_short", "data_long",
             "huge_data", "empty", "no_layout"]
COUNTER = ["=nan", "=inf", "=-inf", "=frac", "<min", ">max"]       # integer, 0 .. 2^53
FINITE = ["=nan", "=inf", "=-inf"]
FLAG = ["=nan", "=inf", "=-inf", "=0.5", "=-1.0", "=2.0"]          # one_of [0, 1]


def test_every_segment_topic_is_covered():
    segmented = {n for n in schema_names()
                 if contract(n).get("type") == "std_msgs/msg/Float64MultiArray"
                 and contract(n).get("codec", "segments") == "segments"}
    assert segmented == set(VALID)


def test_transition_variants_are_what_the_contract_makes_invalid():
    bad = invalid_messages("transition", *VALID["transition"], seed=0, rounds=1)
    expect = STRUCTURE + [seg + k for seg in ("seq", "episode", "step") for k in COUNTER] \
        + [seg + k for seg in ("obs", "action", "reward", "next_obs") for k in FINITE] \
        + [seg + k for seg in ("terminated", "truncated", "eval") for k in FLAG]
    assert [b.kind for b in bad] == expect
    causes = Counter(b.cause for b in bad)
    # layout: label x2, order, stride, offset, dims missing/extra, empty, no layout; size:
    # dim size x2, data short/long/huge; dim_size_only breaks a size and the strides: either.
    # 3 counters x (3 nonfinite, 1 integer, 2 range), 4 x 3 nonfinite, 3 flags x (3 NaN/Inf:
    # nonfinite or range, either is the contract's; 3 range)
    assert causes["layout"] + causes["size"] == 15
    assert causes["layout"] >= 9 and causes["size"] >= 5
    assert causes["integer"] == 3
    assert causes["nonfinite"] + causes["range"] == 3 * 5 + 4 * 3 + 3 * 6
    assert sum(causes.values()) == len(expect)


@pytest.mark.parametrize("name", sorted(VALID))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_variant_refused_with_its_cause(name, seed):
    values, dims = VALID[name]
    bad = invalid_messages(name, values, dims, seed=seed, rounds=2)
    kinds = {b.kind for b in bad}
    assert set(STRUCTURE) <= kinds
    s = load_schema(name)
    for b in bad:                 # (invalid_messages checked this; the cause is kept)
        with pytest.raises(WireError) as exc:
            s.decode(b.msg, dims)
        assert exc.value.cause == b.cause in b.causes, b.kind


def test_plain_command_variants_when_plain_commands_are_allowed():
    bad = invalid_messages("command", *VALID["command"], allow_plain=True, rounds=1)
    by_kind = {b.kind: b.cause for b in bad}
    # without a layout the message is read as a plain command: 0 or 2 values, not act_dim
    assert by_kind["empty"] == by_kind["no_layout"] == "size"
    assert by_kind["stride"] == "layout"


# ---- the set does not follow the codec: a codec that lost a rule fails the helper -----------
class Lenient:
    """The wire codec of a schema without one validation rule (a regression)."""

    def __init__(self, name: str, segment: str, rule: str) -> None:
        from gtmbmf_ros.wire.schema import TopicSchema

        raw = contract(name)
        for seg in raw["segments"]:
            if seg["label"] == segment:
                seg["validation"] = {k: v for k, v in seg["validation"].items() if k != rule}
        self.codec = TopicSchema(name, raw)

    def decode(self, *a, **kw):
        return self.codec.decode(*a, **kw)


def test_a_codec_that_lost_a_rule_fails_the_helper():
    values, dims = VALID["transition"]
    with pytest.raises(AssertionError, match=r"obs=nan: ACCEPTED"):
        invalid_messages("transition", values, dims, codec=Lenient("transition", "obs",
                                                                    "finite"))
    with pytest.raises(AssertionError, match=r"terminated=0\.5: ACCEPTED"):
        invalid_messages("transition", values, dims, codec=Lenient("transition",
                                                                    "terminated", "one_of"))


def test_a_codec_that_names_the_wrong_cause_fails_the_helper():
    s = load_schema("observation")

    class WrongCause:
        def decode(self, msg, dims=None, allow_plain=False):
            try:
                return s.decode(msg, dims, allow_plain)
            except WireError as exc:
                raise WireError("range" if exc.cause == "layout" else exc.cause) from None

    with pytest.raises(AssertionError, match=r"stride: refused as 'range'"):
        invalid_messages("observation", *VALID["observation"], codec=WrongCause())


def test_a_codec_that_refuses_the_valid_message_fails_the_helper():
    class RefusesAll:
        def decode(self, msg, dims=None, allow_plain=False):
            raise WireError("layout")

    with pytest.raises(WireError):
        invalid_messages("episode", *VALID["episode"], codec=RefusesAll())


def test_a_codec_that_alters_values_fails_the_helper():
    s = load_schema("episode")

    class Rounds:
        def decode(self, msg, dims=None, allow_plain=False):
            d = s.decode(msg, dims, allow_plain)
            return {**d, "return": float(np.round(d["return"]))}

    with pytest.raises(AssertionError, match="return"):
        invalid_messages("episode", *VALID["episode"], codec=Rounds())


# ---- actor_weights: shape labels and required meta (msg_schemas/actor_weights.yaml) ---------
def _weights(*tensors: tuple[str, int], meta: bool = True):
    import array

    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    labels = [("version", 1)]
    if meta:
        labels += [("meta/obs_dim:int", 1), ("meta/act_dim:int", 1), ("meta/hidden:ivec", 1),
                   ("meta/act_low:vec", 1), ("meta/act_high:vec", 1)]
    labels += list(tensors)
    values = [1.0] + ([3.0, 1.0, 8.0, -2.0, 2.0] if meta else [])
    values += [0.0] * sum(n for _, n in tensors)
    m = Float64MultiArray()
    rem = len(values)
    for lab, n in labels:
        m.layout.dim.append(MultiArrayDimension(label=lab, size=n, stride=rem))
        rem -= n
    m.data = array.array("d", values)
    return m


@pytest.mark.parametrize("label,size", [
    ("w:99999999999999999999", 1),          # the product overflows an int64
    ("w:4294967296x4294967296", 0),         # ... or wraps round to the segment size
    ("w:2x3", 5),
])
def test_weights_shape_that_does_not_hold_the_segment_is_refused(label, size):
    s = load_schema("actor_weights")
    assert s.decode(_weights(("w:2x3", 6)))["state"]["w"].shape == (2, 3)
    with pytest.raises(WireError) as exc:
        s.decode(_weights((label, size)))
    assert exc.value.cause == "shape"


def test_weights_without_the_actor_meta_are_refused():
    s = load_schema("actor_weights")
    with pytest.raises(WireError) as exc:
        s.decode(_weights(("w:2", 2), meta=False))
    assert exc.value.cause == "layout" and "obs_dim" in exc.value.detail
