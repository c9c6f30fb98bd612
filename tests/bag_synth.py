"""Deterministic synthetic episodes for the bag tests (no rclpy here).

``episodes()`` gives the values a sim would publish; ``events()`` the per-step publish
order (observation, command, /clock, transition, reward, joint_states, next observation,
..., episode summary), shared by the live publisher process (tests/bag_pub.py) and the
offline RunRecorder tests, which encode them as CDR with :func:`encode_cdr` (rosbags, no
rclpy; :func:`f64ma_cdr` also builds malformed Float64MultiArray payloads).
"""
from __future__ import annotations

import numpy as np

OBS_DIM, ACT_DIM = 3, 1
DIMS = {"obs_dim": OBS_DIM, "act_dim": ACT_DIM}
DT = 0.05
# The sim's numbering (gtmbmf_ros.core.episodes.EpisodePlan): `episode` is the training
# episode number, or the eval *block* number for evaluation episodes (an eval block runs
# first, several eval episodes share its number, and train 0 shares index 0 with block 0).
# (index, eval, length, terminated)
SPEC = ((0, 1, 4, 0), (0, 1, 3, 0), (0, 0, 5, 1), (1, 0, 6, 0))


def episodes(spec=SPEC, seed=0):
    """list of dicts: index, eval, ordinal (position in its eval block), terminated,
    truncated, obs (L+1, d), action, reward, name (expected bag folder)."""
    from gtmbmf_ros.bags import episode_dir_name

    rng = np.random.default_rng(seed)
    out, seen = [], {}
    for idx, ev, n, term in spec:
        k = seen.get((idx, ev), 0)
        seen[(idx, ev)] = k + 1
        obs = np.round(rng.normal(size=(n + 1, OBS_DIM)), 6)
        act = np.round(rng.uniform(-2, 2, size=(n, ACT_DIM)), 6)
        rew = np.round(-np.abs(rng.normal(size=n)), 6)
        out.append(dict(index=idx, eval=ev, ordinal=k if ev else None, terminated=term,
                        truncated=1 - term, obs=obs, action=act, reward=rew,
                        name=episode_dir_name(idx, bool(ev), k)))
    return out


def events(eps=None):
    """Publish order as (key, values) with key in observation, command, clock,
    transition, reward, joint_states, episode. Values are schema segment dicts
    (clock: {"t": seconds}; joint_states: {"t", "position", "velocity"})."""
    eps = eps or episodes()
    seq = 0
    step_global = 0
    out = []
    for ep in eps:
        n = len(ep["reward"])
        e = ep["index"]
        out.append(("observation", dict(seq=seq, episode=e, step=0, obs=ep["obs"][0],
                                        eval=ep["eval"])))
        for k in range(n):
            last = k == n - 1
            out.append(("command", dict(seq=seq, action=ep["action"][k])))
            step_global += 1
            t = step_global * DT
            out.append(("clock", {"t": t}))
            out.append(("transition", dict(
                seq=seq, episode=e, step=k, obs=ep["obs"][k], action=ep["action"][k],
                reward=float(ep["reward"][k]), next_obs=ep["obs"][k + 1],
                terminated=int(last and ep["terminated"]),
                truncated=int(last and ep["truncated"]), eval=ep["eval"])))
            out.append(("reward", {"data": float(ep["reward"][k])}))
            out.append(("joint_states", {"t": t, "position": [float(ep["obs"][k + 1][0])],
                                         "velocity": [float(ep["obs"][k + 1][2])]}))
            seq += 1
            if not last:
                out.append(("observation", dict(seq=seq, episode=e, step=k + 1,
                                                obs=ep["obs"][k + 1], eval=ep["eval"])))
        out.append(("episode", {"episode": e, "return": float(ep["reward"].sum()), "length": n,
                                "eval": ep["eval"], "terminated": ep["terminated"],
                                "truncated": ep["truncated"]}))
    return out


def expected_counts(eps=None):
    """Per episode: messages per topic key the sim published for it."""
    eps = eps or episodes()
    return [{"observation": len(e["reward"]), "command": len(e["reward"]),
             "transition": len(e["reward"]), "reward": len(e["reward"]),
             "joint_states": len(e["reward"]), "clock": len(e["reward"]), "episode": 1}
            for e in eps]


TOPIC_TYPES = {
    "/observation": "std_msgs/msg/Float64MultiArray", "/command": "std_msgs/msg/Float64MultiArray",
    "/transition": "std_msgs/msg/Float64MultiArray", "/episode": "std_msgs/msg/Float64MultiArray",
    "/reward": "std_msgs/msg/Float64", "/joint_states": "sensor_msgs/msg/JointState",
    "/clock": "rosgraph_msgs/msg/Clock",
}


def topic_of(key: str, ns: str = "") -> str:
    return "/clock" if key == "clock" else f"{ns}/{key}"


def serialize(obj, msgtype: str) -> bytes:
    """rosbags message object -> CDR bytes (little endian, as rmw publishes)."""
    from gtmbmf_ros.bags import typestore

    return bytes(typestore().serialize_cdr(obj, msgtype))


def f64ma_cdr(labels_sizes: list[tuple[str, int]], data, strides: list[int] | None = None,
              data_offset: int = 0) -> bytes:
    """A Float64MultiArray CDR payload without rclpy: msg_schemas layout convention (one
    dim per segment, stride = remaining length) unless ``strides`` is given."""
    from gtmbmf_ros.bags import typestore

    ts = typestore()
    Dim = ts.types["std_msgs/msg/MultiArrayDimension"]
    Layout = ts.types["std_msgs/msg/MultiArrayLayout"]
    data = np.asarray(data, np.float64).reshape(-1)
    if strides is None:
        total = sum(n for _, n in labels_sizes)
        strides, rem = [], total
        for _, n in labels_sizes:
            strides.append(rem)
            rem -= n
    dims = [Dim(label=lab, size=int(n), stride=int(s))
            for (lab, n), s in zip(labels_sizes, strides)]
    msg = ts.types["std_msgs/msg/Float64MultiArray"](
        layout=Layout(dim=dims, data_offset=data_offset), data=data)
    return serialize(msg, "std_msgs/msg/Float64MultiArray")


def encode_cdr(key: str, values: dict) -> bytes:
    """The CDR bytes rclpy would publish for one event (built with rosbags, no rclpy)."""
    from gtmbmf_ros.bags import typestore
    from gtmbmf_ros.wire import load_schema

    ts = typestore()
    if key in ("observation", "command", "transition", "episode"):
        s = load_schema(key)
        sizes = s.sizes(DIMS)
        data = np.concatenate([np.atleast_1d(np.asarray(values[lab], np.float64))
                               for lab in s.labels])
        return f64ma_cdr([(lab, sizes[lab]) for lab in s.labels], data)
    if key == "reward":
        return serialize(ts.types["std_msgs/msg/Float64"](data=float(values["data"])),
                         "std_msgs/msg/Float64")
    Time = ts.types["builtin_interfaces/msg/Time"]
    sec = int(values["t"])
    stamp = Time(sec=sec, nanosec=int(round((values["t"] - sec) * 1e9)))
    if key == "clock":
        return serialize(ts.types["rosgraph_msgs/msg/Clock"](clock=stamp), "rosgraph_msgs/msg/Clock")
    if key == "joint_states":
        Header = ts.types["std_msgs/msg/Header"]
        m = ts.types["sensor_msgs/msg/JointState"](
            header=Header(stamp=stamp, frame_id=""), name=["hinge"],
            position=np.asarray(values["position"], np.float64),
            velocity=np.asarray(values["velocity"], np.float64), effort=np.zeros(0))
        return serialize(m, "sensor_msgs/msg/JointState")
    raise KeyError(key)
