# Wire contract: episode summary, published once when an episode ends.
topic: episode
type: std_msgs/msg/Float64MultiArray
qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 100}
publisher: sim
subscribers: [learner, recorder]
units: mixed, see segments
doc: >
  Episode summary (chosen over DiagnosticArray so it is plottable and cheap to
  validate). The learner uses it for Agent.end_episode(return) and eval returns.
segments:
  - {label: episode, size: 1, units: count, doc: Episode index that just ended.,
     validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: return, size: 1, units: reward, doc: Undiscounted sum of rewards., validation: {finite: true}}
  - {label: length, size: 1, units: steps, doc: Number of env steps in the episode.,
     validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: eval, size: 1, units: flag, doc: 1 for an evaluation episode., validation: {one_of: [0, 1]}}
  - {label: terminated, size: 1, units: flag, doc: 1 if it ended in a terminal state., validation: {one_of: [0, 1]}}
  - {label: truncated, size: 1, units: flag, doc: 1 if it was cut (time limit or physics error)., validation: {one_of: [0, 1]}}
