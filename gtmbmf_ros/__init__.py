"""gtmbmf_ros: model-based / model-free RL on MuJoCo, wired through ROS 2 (see docs/architecture.md)."""

__version__ = "0.1.0"
