"""Environment factory: our MJCF pendulum or any gymnasium id, behind a PhysicsGuard.

``make_env(env_id, seed)`` returns ``PhysicsGuard(gymnasium.make(env_id, **kwargs))``.
The guard turns physics failures into a clean episode end instead of an exception.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ..core.spec import ConfigError

try:  # mujoco is a hard dependency, but keep the classic envs usable without it
    import mujoco
except ImportError:  # pragma: no cover
    mujoco = None

# MuJoCo warnings that mean the integration blew up. On these MuJoCo resets mjData to the
# model's initial state (so the observation looks finite but is meaningless).
_DIVERGENCE_WARNINGS = (
    ("mjWARN_BADQPOS", "bad qpos (NaN/Inf/huge)"),
    ("mjWARN_BADQVEL", "bad qvel (NaN/Inf/huge)"),
    ("mjWARN_BADQACC", "bad qacc (NaN/Inf/huge)"),
    ("mjWARN_BADCTRL", "bad ctrl (NaN/Inf/huge)"),
)


def mujoco_handles(env: gym.Env):
    """``(model, data)`` of a MuJoCo-backed env (any wrapper depth), else ``None``."""
    if mujoco is None:
        return None
    base = env.unwrapped
    model = getattr(base, "model", None)
    data = getattr(base, "data", None)
    if isinstance(model, mujoco.MjModel) and isinstance(data, mujoco.MjData):
        return model, data
    return None


def _scalar_joints(model):
    """Indices of 1-dof joints (hinge/slide); free and ball joints have no JointState scalar."""
    keep = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    return [j for j in range(model.njnt) if int(model.jnt_type[j]) in keep]


def joint_state(env: gym.Env) -> tuple[list[str], np.ndarray, np.ndarray]:
    """``(names, positions, velocities)`` for sensor_msgs/JointState.

    MuJoCo envs: every hinge/slide joint of the model, in model order, named as in the MJCF
    (unnamed joints become ``joint<i>``). Free/ball joints are left out (no scalar position).
    Box2D envs (LunarLander: its two legs, in the order of the observation's leg-contact
    flags): every revolute joint of the world, in creation order, named ``joint<i>`` (Box2D
    joints have no names), angle in rad and speed in rad/s.
    Classic Pendulum-v1 (no MuJoCo): one joint ``theta`` from ``env.unwrapped.state``.
    """
    handles = mujoco_handles(env)
    if handles is not None:
        model, data = handles
        names, pos, vel = [], [], []
        for j in _scalar_joints(model):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
            names.append(name)
            pos.append(float(data.qpos[model.jnt_qposadr[j]]))
            vel.append(float(data.qvel[model.jnt_dofadr[j]]))
        return names, np.asarray(pos, dtype=np.float64), np.asarray(vel, dtype=np.float64)
    box2d = _box2d_joints(env)
    if box2d:
        return ([f"joint{i}" for i in range(len(box2d))],
                np.array([j.angle for j in box2d], dtype=np.float64),
                np.array([j.speed for j in box2d], dtype=np.float64))
    state = getattr(env.unwrapped, "state", None)
    if state is not None and np.size(state) == 2:
        th, thdot = np.asarray(state, dtype=np.float64).reshape(2)
        return ["theta"], np.array([th]), np.array([thdot])
    raise TypeError(f"joint_state: don't know how to read joints of {env.unwrapped!r}")


def _box2d_joints(env: gym.Env) -> list:
    """The revolute joints of a Box2D env's world (any wrapper depth), in creation order; []
    for any other env. Read by attribute: Box2D is gymnasium's import, not ours."""
    world = getattr(env.unwrapped, "world", None)
    joints = getattr(world, "joints", None) or []
    return [j for j in joints if type(j).__name__ == "b2RevoluteJoint"]


def step_seconds(env: gym.Env, default: float = 0.05) -> float:
    """Simulated seconds per env step: the env's ``dt`` (MuJoCo, classic control), else one
    frame of its ``render_fps`` (Box2D: LunarLander steps its world at 1/50 s), else
    ``default``."""
    base = env.unwrapped
    dt = getattr(base, "dt", None)
    if dt:
        return float(dt)
    fps = (getattr(base, "metadata", None) or {}).get("render_fps")
    return 1.0 / float(fps) if fps else float(default)


def _finite(x) -> bool:
    try:
        return bool(np.all(np.isfinite(np.asarray(x, dtype=np.float64))))
    except (TypeError, ValueError):
        return False


class PhysicsGuard(gym.Wrapper):
    """Ends the episode cleanly on physics failure; ``step`` never raises.

    A failure is any exception from the wrapped ``step`` (e.g. ``mujoco.FatalError``), a
    non-finite observation or reward, a rise of MuJoCo's divergence warning counters
    (``data.warning[mjWARN_BADQACC]`` etc.) or MuJoCo's time running backwards (it resets
    mjData on divergence). Then ``step`` returns the last finite observation, reward 0.0,
    ``terminated=True``, ``truncated=False`` and ``info["physics_error"] = <text>``. The env
    must be reset afterwards; stepping again before ``reset`` repeats that answer.
    ``self.physics_errors`` counts failures over the wrapper's lifetime.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self._last_obs = None
        self._broken: str | None = None
        self.physics_errors = 0
        self._warn_ids = []
        if mujoco is not None:
            for name, text in _DIVERGENCE_WARNINGS:
                if hasattr(mujoco.mjtWarning, name):
                    self._warn_ids.append((int(getattr(mujoco.mjtWarning, name)), text))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._broken = None
        self._clear_warnings()
        self._last_obs = np.array(obs, copy=True) if _finite(obs) else None
        return obs, info

    def _clear_warnings(self):
        handles = mujoco_handles(self.env)
        if handles is None:
            return
        data = handles[1]
        for idx, _ in self._warn_ids:
            data.warning[idx].number = 0

    def _fail(self, text: str):
        self._broken = text
        self.physics_errors += 1
        obs = self._last_obs
        if obs is None:  # no finite observation seen yet: zeros of the right shape
            space = self.observation_space
            obs = np.zeros(space.shape, dtype=space.dtype) if space.shape else np.zeros(1)
        return np.array(obs, copy=True), 0.0, True, False, {"physics_error": text}

    def step(self, action):
        if self._broken is not None:
            return self._fail(f"step after physics error ({self._broken}); call reset()")
        if not _finite(action):
            return self._fail("non-finite action")
        handles = mujoco_handles(self.env)
        t0 = None
        if handles is not None:
            self._clear_warnings()
            t0 = float(handles[1].time)
        try:
            obs, reward, terminated, truncated, info = self.env.step(action)
        except Exception as exc:  # noqa: BLE001 - the whole point is to never raise
            return self._fail(f"{type(exc).__name__}: {exc}")
        if handles is not None:
            data = handles[1]
            bad = [text for idx, text in self._warn_ids if data.warning[idx].number > 0]
            if bad:
                return self._fail("MuJoCo divergence: " + ", ".join(bad))
            if data.time < t0:
                return self._fail("MuJoCo reset its state during step (simulation diverged)")
        if not _finite(obs):
            return self._fail("non-finite observation")
        if not _finite(reward):
            return self._fail("non-finite reward")
        self._last_obs = np.array(obs, copy=True)
        return obs, reward, terminated, truncated, info


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _install_hint(exc: BaseException) -> str:
    if isinstance(exc, gym.error.DependencyNotInstalled) and "box2d" in str(exc).lower():
        return " (this package's box2d extra: pip install -e '.[box2d]', or make venv)"
    return ""


def make_env(env_id: str, seed: int | None = None, **kwargs) -> gym.Env:
    """Build ``env_id`` (``gtmbmf/MujocoPendulum-v0`` or any gymnasium id), guarded and seeded.

    With a seed, the env is reset once with it and its action and observation spaces are
    seeded with it, so ``make_env(id, s)`` followed by plain ``reset()`` calls is
    reproducible. ``kwargs`` go to ``gymnasium.make`` (``render_mode``, ``max_episode_steps``
    ...). An id gymnasium cannot make (unknown, a removed version, a missing dependency)
    raises ``ConfigError`` with one line that says why.
    """
    from gtmbmf_ros import envs as _envs  # noqa: F401  (registers our ids)

    try:
        inner = gym.make(env_id, **kwargs)
    except gym.error.Error as exc:  # unknown id or version, a missing extra (Box2D)
        raise ConfigError(f"env_id {env_id}: {_one_line(exc)}{_install_hint(exc)}") from None
    env = PhysicsGuard(inner)
    if seed is not None:
        seed = int(seed)
        env.reset(seed=seed)
        env.action_space.seed(seed)
        env.observation_space.seed(seed)
    return env


__all__ = ["PhysicsGuard", "make_env", "mujoco_handles", "joint_state", "step_seconds"]
