"""MuJoCo pendulum that reproduces gymnasium's Pendulum-v1 (see pendulum.xml for the mechanics).

Observation ``[cos(theta), sin(theta), theta_dot]`` (float32), action ``Box(-2, 2, (1,))``,
reward ``-(angle_normalize(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2)`` on the pre-step state,
start state ``theta ~ U[-pi, pi]``, ``theta_dot ~ U[-1, 1]`` drawn exactly like Pendulum-v1
(same ``np_random.uniform`` call, so the same seed gives the same start state).
The 200-step limit comes from the gymnasium registration (TimeLimit wrapper).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

XML_PATH = Path(__file__).with_name("pendulum.xml")

MAX_SPEED = 8.0
MAX_TORQUE = 2.0
DEFAULT_X = np.pi
DEFAULT_Y = 1.0


def angle_normalize(x):
    return ((x + np.pi) % (2 * np.pi)) - np.pi


class MujocoPendulumEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, render_mode: str | None = None, xml_path: str | Path | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unsupported render_mode {render_mode!r}")
        self.render_mode = render_mode
        self.model = mujoco.MjModel.from_xml_path(str(xml_path or XML_PATH))
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        self.max_speed = MAX_SPEED
        self.max_torque = MAX_TORQUE
        self._hinge_qpos = int(self.model.jnt_qposadr[0])
        self._hinge_dof = int(self.model.jnt_dofadr[0])
        high = np.array([1.0, 1.0, self.max_speed], dtype=np.float32)
        self.action_space = spaces.Box(
            low=-self.max_torque, high=self.max_torque, shape=(1,), dtype=np.float32
        )
        self.observation_space = spaces.Box(low=-high, high=high, dtype=np.float32)
        self.last_u = None
        self._renderer = None

    # ---- state helpers (used by the sim node and the tests) --------------------------------
    def joint_names(self) -> list[str]:
        return [
            mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_JOINT, j)
            for j in range(self.model.njnt)
        ]

    def qpos(self) -> np.ndarray:
        return self.data.qpos.copy()

    def qvel(self) -> np.ndarray:
        return self.data.qvel.copy()

    @property
    def state(self) -> np.ndarray:
        """``[theta, theta_dot]`` like Pendulum-v1's ``state`` attribute."""
        return np.array(
            [self.data.qpos[self._hinge_qpos], self.data.qvel[self._hinge_dof]], dtype=np.float64
        )

    def set_state(self, theta: float, theta_dot: float) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._hinge_qpos] = theta
        self.data.qvel[self._hinge_dof] = theta_dot
        mujoco.mj_forward(self.model, self.data)

    # ---- gymnasium API --------------------------------------------------------------------
    def _get_obs(self) -> np.ndarray:
        th, thdot = self.state
        return np.array([np.cos(th), np.sin(th), thdot], dtype=np.float32)

    def step(self, action):
        th, thdot = self.state
        u = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -self.max_torque,
                          self.max_torque)[0])
        self.last_u = u
        costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)

        self.data.ctrl[0] = u
        mujoco.mj_step(self.model, self.data)
        # Pendulum-v1 clips the new velocity *before* integrating the angle. Semi-implicit
        # Euler with no damping gives qpos' = qpos + qvel' dt, so re-integrate with the
        # clipped velocity when the clip bites.
        v = self.data.qvel[self._hinge_dof]
        if abs(v) > self.max_speed:
            v = float(np.clip(v, -self.max_speed, self.max_speed))
            self.data.qvel[self._hinge_dof] = v
            self.data.qpos[self._hinge_qpos] = th + v * self.dt
        # keep derived quantities (xpos etc., used for rendering / joint state) consistent
        mujoco.mj_kinematics(self.model, self.data)
        return self._get_obs(), -float(costs), False, False, {}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options is None:
            high = np.array([DEFAULT_X, DEFAULT_Y])
        else:
            x = float(options.get("x_init", DEFAULT_X))
            y = float(options.get("y_init", DEFAULT_Y))
            high = np.array([x, y])
        th, thdot = self.np_random.uniform(low=-high, high=high)
        self.set_state(th, thdot)
        self.last_u = None
        return self._get_obs(), {}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, 500, 500)
        self._renderer.update_scene(self.data, camera="front")
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
