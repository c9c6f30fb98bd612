<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gtmbmf_ros</name>
  <version>0.1.0</version>
  <description>
    Model-based / model-free reinforcement learning on MuJoCo environments, split into
    ROS 2 nodes (sim, policy, learner, recorder) that talk over typed topics.
  </description>
  <maintainer email="gtmbmf@example.com">gtmbmf_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- one per third-party import (tests/test_packaging.py derives this list from the code) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- interfaces: imported in code and by name from msg_schemas/*.yaml -->
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- `make venv` pins torch 2.13.0 (CPU); rosdep's key installs the distribution's build -->
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-gymnasium-pip</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <!-- LunarLanderContinuous (config/lunar_lander.yaml) needs Box2D and pygame-ce, which only
       gymnasium imports (no import of ours, so no key above): `pip install "gymnasium[box2d]"`
       or the package's box2d extra; without them that task is refused with one line -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- rosdep has no key for the mcap package itself; this one's pip package depends on it -->
  <exec_depend>mcap-ros2-support</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
