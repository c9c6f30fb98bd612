# Wire contract: sim -> policy observation (one message per env step).
topic: observation              # relative: __ns:=/robot1 makes it /robot1/observation
type: std_msgs/msg/Float64MultiArray
qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 100}
publisher: sim
subscribers: [policy, recorder]
units: mixed, see segments
doc: >
  Observation of the environment after a reset or a step. In lockstep mode the
  sim publishes one observation and waits for the `command` whose `seq` equals
  this `seq` before stepping. The first observation of an episode has step 0.
segments:
  - label: seq
    size: 1
    units: count
    doc: Monotonic message counter of this sim (never reset across episodes); commands echo it.
    validation: {integer: true, min: 0, max: 9007199254740992}
  - label: episode
    size: 1
    units: count
    doc: Episode index, 0-based.
    validation: {integer: true, min: 0, max: 9007199254740992}
  - label: step
    size: 1
    units: count
    doc: Step index inside the episode, 0 right after reset.
    validation: {integer: true, min: 0, max: 9007199254740992}
  - label: obs
    size: obs_dim
    units: "env-defined (pendulum: cos(theta), sin(theta) [1], theta_dot [rad/s])"
    doc: Observation vector exactly as the gymnasium env returns it.
    validation: {finite: true}
  - label: eval
    size: 1
    units: flag
    doc: 1 during an evaluation episode (the policy acts deterministically, no noise).
    validation: {one_of: [0, 1]}
