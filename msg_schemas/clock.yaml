# Wire contract: simulation clock (only when use_sim_time is on).
topic: /clock                   # ABSOLUTE on purpose: rclpy/rclcpp TimeSource subscribes to /clock
type: rosgraph_msgs/msg/Clock
qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 100}
publisher: sim
subscribers: [policy, learner, recorder]
units: s (builtin_interfaces/Time, sim time = step * dt)
doc: >
  Published by the sim after every physics step when use_sim_time is true.
  Reliable publisher matches TimeSource's best-effort subscription. Being
  absolute, two namespaced robots sharing a domain must remap it
  (/clock:=/robot1/clock on every node of that robot) or use separate domains.
