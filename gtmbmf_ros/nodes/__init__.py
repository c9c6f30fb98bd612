"""Thin rclpy adapters around gtmbmf_ros.core: messages in, core calls, messages out."""
