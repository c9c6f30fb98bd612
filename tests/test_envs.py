"""Environment tests: MJCF pendulum == Pendulum-v1, registration, seeding, PhysicsGuard, joints."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.envs.classic_control.pendulum import PendulumEnv

from gtmbmf_ros.envs import (
    PENDULUM_ID,
    MujocoPendulumEnv,
    PhysicsGuard,
    joint_state,
    make_env,
    mujoco_handles,
)

# Achieved: states agree to ~1e-12 over 200 steps (float rounding only), float32
# observations bit-identical. The bounds below leave head room but catch any real mismatch
# (a wrong inertia, gravity, clip or integrator shows up at 1e-3 or worse within a few steps).
STATE_TOL = 1e-9
OBS_TOL = 1e-6
REWARD_TOL = 1e-9


def _run_pair(theta0, thetadot0, actions):
    ref = PendulumEnv()
    ref.reset(seed=0)
    ref.state = np.array([theta0, thetadot0], dtype=np.float64)
    mj = MujocoPendulumEnv()
    mj.reset(seed=0)
    mj.set_state(theta0, thetadot0)
    out = []
    for u in actions:
        o_ref, r_ref, *_ = ref.step(u)
        o_mj, r_mj, *_ = mj.step(u)
        out.append((o_ref, r_ref, ref.state.copy(), o_mj, r_mj, mj.state.copy()))
    return out


@pytest.mark.parametrize(
    "theta0, thetadot0, action_kind",
    [
        (np.pi, 0.0, "random"),  # hanging down
        (0.3, -0.7, "random"),
        (-2.9, 1.0, "random"),
        (1.0, 0.5, "max"),  # constant +2 torque: spins up and hits the 8 rad/s clip
        (-0.5, 0.0, "over"),  # actions outside [-2, 2]: both must clip the same way
    ],
)
def test_mjcf_pendulum_matches_pendulum_v1(theta0, thetadot0, action_kind):
    rng = np.random.default_rng(1234)
    if action_kind == "random":
        actions = rng.uniform(-2.0, 2.0, size=(200, 1))
    elif action_kind == "max":
        actions = np.full((200, 1), 2.0)
    else:
        actions = rng.uniform(-6.0, 6.0, size=(200, 1))
    rows = _run_pair(theta0, thetadot0, actions)
    clipped = False
    for t, (o_ref, r_ref, s_ref, o_mj, r_mj, s_mj) in enumerate(rows):
        assert o_mj.dtype == np.float32 and o_mj.shape == (3,)
        np.testing.assert_allclose(o_mj, o_ref, rtol=0, atol=OBS_TOL, err_msg=f"obs at step {t}")
        assert abs(r_mj - r_ref) <= REWARD_TOL, f"reward at step {t}: {r_mj} vs {r_ref}"
        np.testing.assert_allclose(s_mj, s_ref, rtol=0, atol=STATE_TOL, err_msg=f"state at step {t}")
        clipped |= abs(s_ref[1]) >= 8.0 - 1e-12
    if action_kind == "max":
        assert clipped, "the constant-torque case must exercise the velocity clip"


def test_mjcf_model_constants():
    env = MujocoPendulumEnv()
    m = env.model
    assert m.opt.timestep == pytest.approx(0.05)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -10])
    assert env.joint_names() == ["hinge"]
    assert m.dof_damping[0] == 0 and m.dof_armature[0] == 0
    np.testing.assert_allclose(m.actuator_ctrlrange[0], [-2, 2])
    assert m.actuator_gear[0, 0] == 1
    # inertia about the hinge = 1/3 (uniform rod, m = l = 1): upright (no gravity torque),
    # u = 1 gives theta_ddot = 3; at theta = pi/2, u = 0 gives 3 g / (2 l) = 15
    d = env.data
    env.set_state(0.0, 0.0)
    d.ctrl[0] = 1.0
    mujoco.mj_forward(m, d)
    assert d.qacc[0] == pytest.approx(3.0, abs=1e-12)
    env.set_state(np.pi / 2, 0.0)
    d.ctrl[0] = 0.0
    mujoco.mj_forward(m, d)
    assert d.qacc[0] == pytest.approx(15.0, abs=1e-12)


def test_registration_and_truncation():
    env = gym.make(PENDULUM_ID)
    assert env.spec.max_episode_steps == 200
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    steps = 0
    while True:
        obs, r, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
        assert not terminated
        assert r <= 0.0
        if truncated:
            break
        assert steps < 300
    assert steps == 200
    env.close()


def test_start_state_distribution_matches_pendulum_v1():
    # same np_random call as Pendulum-v1: the same seed gives the same start observation
    for seed in (0, 1, 17):
        o_ref, _ = gym.make("Pendulum-v1").reset(seed=seed)
        o_mj, _ = gym.make(PENDULUM_ID).reset(seed=seed)
        np.testing.assert_array_equal(o_mj, o_ref)


@pytest.mark.parametrize("env_id", [PENDULUM_ID, "Pendulum-v1", "InvertedPendulum-v5"])
def test_seeding_reproducible(env_id):
    def rollout(seed):
        env = make_env(env_id, seed)
        obs, _ = env.reset()
        traj = [obs]
        for _ in range(30):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            traj.append(np.append(obs, r))
            if term or trunc:
                obs, _ = env.reset()
        env.close()
        return np.concatenate([np.ravel(x) for x in traj])

    a, b, c = rollout(7), rollout(7), rollout(8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.fixture(autouse=True)
def _mujoco_log_in_tmp(tmp_path, monkeypatch):
    # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT; keep that out of the checkout
    monkeypatch.chdir(tmp_path)


def test_physics_guard_nan_qvel_ends_episode():
    env = make_env(PENDULUM_ID, seed=0)
    obs0, _ = env.reset(seed=0)
    obs1, *_ = env.step(np.array([0.5], dtype=np.float32))
    model, data = mujoco_handles(env)
    data.qvel[:] = np.nan
    obs, r, terminated, truncated, info = env.step(np.array([0.0], dtype=np.float32))
    assert terminated is True and truncated is False
    assert r == 0.0
    assert "physics_error" in info and info["physics_error"]
    np.testing.assert_array_equal(obs, obs1)  # last finite observation
    # stepping again without reset still does not raise
    obs, r, terminated, _, info = env.step(np.array([0.0], dtype=np.float32))
    assert terminated and "physics_error" in info
    # reset recovers
    obs, _ = env.reset()
    assert np.all(np.isfinite(obs))
    obs, r, terminated, _, info = env.step(np.array([0.0], dtype=np.float32))
    assert not terminated and "physics_error" not in info
    assert env.physics_errors == 2


def test_physics_guard_huge_force_mujoco_divergence():
    """A huge generalized force makes MuJoCo flag BADQACC and reset mjData silently."""
    env = make_env("InvertedPendulum-v5", seed=0)
    env.reset(seed=0)
    model, data = mujoco_handles(env)
    data.qfrc_applied[:] = 1e300
    obs, r, terminated, truncated, info = env.step(env.action_space.sample())
    assert terminated and not truncated and r == 0.0
    assert "divergence" in info["physics_error"] or "non-finite" in info["physics_error"]


class _Exploding(gym.Wrapper):
    def __init__(self, env, on_step, exc):
        super().__init__(env)
        self.n, self.on_step, self.exc = 0, on_step, exc

    def step(self, action):
        self.n += 1
        if self.n == self.on_step:
            raise self.exc
        return self.env.step(action)


@pytest.mark.parametrize(
    "exc", [mujoco.FatalError("simulated mjERROR"), RuntimeError("boom"), FloatingPointError()]
)
def test_physics_guard_exception_from_step(exc):
    env = PhysicsGuard(_Exploding(gym.make(PENDULUM_ID), on_step=3, exc=exc))
    env.reset(seed=1)
    for _ in range(2):
        _, _, term, _, info = env.step(np.array([0.0], dtype=np.float32))
        assert not term
    obs, r, term, trunc, info = env.step(np.array([0.0], dtype=np.float32))
    assert term and not trunc and r == 0.0
    assert type(exc).__name__ in info["physics_error"]
    assert np.all(np.isfinite(obs))


class _NaNReward(gym.Wrapper):
    def step(self, action):
        obs, r, te, tr, info = self.env.step(action)
        return obs, float("nan"), te, tr, info


def test_physics_guard_non_finite_reward_and_action():
    env = PhysicsGuard(_NaNReward(gym.make("Pendulum-v1")))
    env.reset(seed=0)
    _, r, term, _, info = env.step(np.array([0.0], dtype=np.float32))
    assert term and r == 0.0 and "reward" in info["physics_error"]
    env = make_env(PENDULUM_ID, seed=0)
    _, r, term, _, info = env.step(np.array([np.nan], dtype=np.float32))
    assert term and "action" in info["physics_error"]


def test_joint_state_half_cheetah():
    env = make_env("HalfCheetah-v5", seed=0)
    model, data = mujoco_handles(env)
    expected = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    names, pos, vel = joint_state(env)
    assert names == expected
    assert names[:3] == ["rootx", "rootz", "rooty"] and "bthigh" in names and len(names) == 9
    np.testing.assert_array_equal(pos, data.qpos)
    np.testing.assert_array_equal(vel, data.qvel)
    env.close()


def test_joint_state_pendulums():
    env = make_env(PENDULUM_ID, seed=0)
    names, pos, vel = joint_state(env)
    base = env.unwrapped
    assert names == base.joint_names() == ["hinge"]
    np.testing.assert_array_equal(pos, base.qpos())
    np.testing.assert_array_equal(vel, base.qvel())
    env = make_env("Pendulum-v1", seed=0)
    names, pos, vel = joint_state(env)
    assert names == ["theta"]
    np.testing.assert_array_equal([pos[0], vel[0]], env.unwrapped.state)


@pytest.mark.parametrize("env_id", ["Hopper-v5", "Walker2d-v5"])
def test_factory_other_mujoco_ids(env_id):
    env = make_env(env_id, seed=0)
    obs, _ = env.reset()
    assert env.observation_space.contains(obs.astype(env.observation_space.dtype))
    obs, r, *_ = env.step(env.action_space.sample())
    names, pos, vel = joint_state(env)
    assert len(names) == len(pos) == len(vel) > 0
    env.close()
