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
segments:
  - {label: ingested, size: 1, units: count, doc: Training transitions ingested from this source.,
     validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: episode, size: 1, units: count, doc: The learner's schedule episode (all sources)., 
     validation: {integer: true, min: 0, max: 9007199254740992}}
