"""Environments: the MJCF pendulum (``gtmbmf/MujocoPendulum-v0``) and the guarded factory.

Importing this package registers ``gtmbmf/MujocoPendulum-v0`` with gymnasium (once). The
other shipped tasks are gymnasium's own ids: MuJoCo's (``HalfCheetah-v5`` ...) and
``LunarLanderContinuous-v3`` (Box2D: the package's box2d extra).
"""

import gymnasium as gym

PENDULUM_ID = "gtmbmf/MujocoPendulum-v0"
# the paper's lunar-lander-continuous (S in R^8, A in R^2); gymnasium 1.x has only v3
LUNAR_LANDER_ID = "LunarLanderContinuous-v3"

if PENDULUM_ID not in gym.registry:
    gym.register(
        id=PENDULUM_ID,
        entry_point="gtmbmf_ros.envs.mujoco_pendulum:MujocoPendulumEnv",
        max_episode_steps=200,
    )

from gtmbmf_ros.envs.factory import (PhysicsGuard, joint_state, make_env,  # noqa: E402
                                     mujoco_handles, step_seconds)
from gtmbmf_ros.envs.mujoco_pendulum import MujocoPendulumEnv  # noqa: E402

__all__ = [
    "LUNAR_LANDER_ID",
    "PENDULUM_ID",
    "MujocoPendulumEnv",
    "PhysicsGuard",
    "joint_state",
    "make_env",
    "mujoco_handles",
    "step_seconds",
]
