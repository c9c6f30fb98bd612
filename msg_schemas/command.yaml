# Wire contract: policy -> sim action command.
topic: command
type: std_msgs/msg/Float64MultiArray
qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 100}
publisher: policy
subscribers: [sim, recorder]
units: "env action units (pendulum: joint torque [N m])"
doc: >
  Action command, following the ros2_control forward-command convention
  (forward_command_controller: Float64MultiArray whose data are the joint
  commands) extended with a leading `seq` segment that names the observation
  this command answers, so lockstep training can pair them.
  Real-time mode also accepts a plain ros2_control forward command: empty
  layout.dim and exactly act_dim data values (see `plain_fallback`); it decodes
  to {action} without `seq`. Lockstep mode rejects it (cause `layout`).
  The sim clips the action to the env bounds; values must be finite.
plain_fallback: action          # segment a plain (layout-less) message maps to
segments:
  - label: seq
    size: 1
    units: count
    doc: The `seq` of the observation this action answers.
    validation: {integer: true, min: 0, max: 9007199254740992}
  - label: action
    size: act_dim
    units: env action units
    doc: Action vector (clipped to the action space by the sim).
    validation: {finite: true}
