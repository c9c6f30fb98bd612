"""Environments: the MJCF pendulum (``gtmbmf/MujocoPendulum-v0``) and the guarded factory.

Importing this package registers ``gtmbmf/MujocoPendulum-v0`` with gymnasium (once).
"""

import gymnasium as gym

PENDULUM_ID = "gtmbmf/MujocoPendulum-v0"

if PENDULUM_ID not in gym.registry:
    gym.register(
        id=PENDULUM_ID,
        entry_point="gtmbmf_ros.envs.mujoco_pendulum:MujocoPendulumEnv",
        max_episode_steps=200,
    )

from gtmbmf_ros.envs.factory import PhysicsGuard, joint_state, make_env, mujoco_handles  # noqa: E402
from gtmbmf_ros.envs.mujoco_pendulum import MujocoPendulumEnv  # noqa: E402

__all__ = [
    "PENDULUM_ID",
    "MujocoPendulumEnv",
    "PhysicsGuard",
    "joint_state",
    "make_env",
    "mujoco_handles",
]
