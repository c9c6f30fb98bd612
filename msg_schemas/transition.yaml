# Wire contract: sim -> learner experience transition (one per env step).
topic: transition
type: std_msgs/msg/Float64MultiArray
qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
publisher: sim
subscribers: [learner, recorder]
units: mixed, see segments
doc: >
  One (s, a, r, s', terminated, truncated) transition. Reliable with a large
  depth so bursts are not lost; the learner counts gaps in `seq` as drops.
  `action` is the action actually applied (after clipping).
segments:
  - {label: seq, size: 1, units: count, doc: sim seq of the observation `obs` (same counter as `observation`).,
     validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: episode, size: 1, units: count, doc: "Episode index, 0-based.",
     validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: step, size: 1, units: count, doc: Step index of `obs` in the episode.,
     validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: obs, size: obs_dim, units: env-defined, doc: Observation s before the step., validation: {finite: true}}
  - {label: action, size: act_dim, units: env action units, doc: Applied (clipped) action a., validation: {finite: true}}
  - {label: reward, size: 1, units: reward, doc: Reward r of the step., validation: {finite: true}}
  - {label: next_obs, size: obs_dim, units: env-defined, doc: Observation s' after the step (the final one if the episode ended)., validation: {finite: true}}
  - {label: terminated, size: 1, units: flag, doc: 1 if the MDP reached a terminal state., validation: {one_of: [0, 1]}}
  - {label: truncated, size: 1, units: flag, doc: 1 if the episode was cut by the time limit or a physics error., validation: {one_of: [0, 1]}}
  - {label: eval, size: 1, units: flag, doc: 1 if the step belongs to an evaluation episode (learner must not train on it)., validation: {one_of: [0, 1]}}
