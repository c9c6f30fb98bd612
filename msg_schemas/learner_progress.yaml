# Wire contract: learner -> sim back-pressure (bounded learner lag in lockstep mode).
topic: learner_progress
type: std_msgs/msg/Float64MultiArray
qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
publisher: learner
subscribers: [sim, recorder]
units: counts
doc: >
  How many training transitions from this source (this namespace's sim) the learner has put in
  its buffer and trained on. In lockstep the sim publishes its next observation only while
  (training transitions sent - ingested) <= max_lag, so the learner never falls behind by more
  than max_lag steps and the ROS loop performs the in-process trainer's updates per env step.
  The last three segments are this source's training budget as the learner counts it, the open
  training episode counted as if it had just ended (what happens when its sim restarts): a sim
  that (re)starts adopts them from its first learner_progress, so a restarted sim neither
  re-runs the training budget nor the evaluation blocks already done.
segments:
  - {label: ingested, size: 1, units: count, doc: Training transitions ingested from this source.,
     validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: episode, size: 1, units: count, doc: The learner's schedule episode (all sources)., 
     validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: train_episodes, size: 1, units: count, doc: Training episodes from this source (the open one included).,
     validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: train_steps, size: 1, units: count, doc: Training steps of those episodes (counts towards total_steps).,
     validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: eval_due, size: 1, units: flag, doc: 1 if the learner expects this source's evaluation block before its next training episode.,
     validation: {one_of: [0, 1]}}
