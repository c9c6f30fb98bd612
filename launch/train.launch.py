"""ros2 launch gtmbmf_ros train.launch.py [params_file:=...] [record:=true] [learner_ns:=]

The ROS 2 launch equivalent of ``python -m gtmbmf_ros.launch`` (which pip-only machines use,
since ros2 launch has no wheels): learner, policy and sim with one params file, and the bag
recorder when record:=true.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    params = LaunchConfiguration("params_file")
    default_params = PathJoinSubstitution([FindPackageShare("gtmbmf_ros"), "config",
                                           "pendulum.yaml"])

    def node(executable: str, **kw) -> Node:
        return Node(package="gtmbmf_ros", executable=executable, name=executable,
                    parameters=[params], output="screen", emulate_tty=True, **kw)

    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="ROS params file (shared /** block + per node)"),
        DeclareLaunchArgument("record", default_value="false",
                              description="record every loop topic to MCAP bags"),
        node("learner"),
        node("policy"),
        node("sim"),
        node("recorder", condition=IfCondition(LaunchConfiguration("record"))),
    ])
