# Wire contract: sim node health.
topic: sim_status
type: diagnostic_msgs/msg/DiagnosticArray
qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
publisher: sim
subscribers: [recorder]
units: mixed, see keys
doc: >
  One DiagnosticStatus from the sim node, published once per second; numbers are
  formatted with repr() so they round-trip.
keys:
  - {key: "seq", units: count, doc: "observations published"}
  - {key: "sim_steps", units: count, doc: "env steps taken"}
  - {key: "sent_train", units: count, doc: "training transitions published"}
  - {key: "ingested", units: count, doc: "learner progress seen"}
  - {key: "stale_commands", units: count, doc: "commands ignored (wrong seq: duplicates of resends, late answers)"}
  - {key: "physics_errors", units: count, doc: "episodes ended by a physics error"}
  - {key: "resyncs", units: count, doc: "times the learner's progress stalled and the sim went on"}
  - {key: "waiting", units: flag, doc: "1 while held back: by the learner (lockstep lag; real time: no learner listens yet or any more) or the recorder"}
  - {key: "learner_holds", units: count, doc: "real time: times the robot was held because no learner listened any more"}
  - {key: "dropped/<topic>/<cause>", units: count, doc: "messages rejected by the codec"}
