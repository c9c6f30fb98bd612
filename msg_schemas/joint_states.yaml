# Wire contract: joint state of the simulated robot (robot_state_publisher / RViz compatible).
topic: joint_states
type: sensor_msgs/msg/JointState
qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 100}
publisher: sim
subscribers: [recorder]
units: {position: rad, velocity: rad/s, effort: N m}
doc: >
  Standard sensor_msgs/JointState: header.stamp = sim (or ROS) time, name = MJCF
  joint names, position / velocity from MuJoCo qpos / qvel, effort = applied
  actuator force. Box2D tasks (LunarLander): the world's revolute joints (the
  lander's two legs) as joint0, joint1 (Box2D joints have no names), angle and
  angular speed. Published once per env step.
