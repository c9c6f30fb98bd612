# Wire contract: evaluator node health.
topic: evaluator_status
type: diagnostic_msgs/msg/DiagnosticArray
qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
publisher: evaluator
subscribers: [recorder]
units: mixed, see keys
doc: >
  One DiagnosticStatus from the evaluator node, published once per second; numbers are
  formatted with repr() so they round-trip.
keys:
  - {key: "evaluations", units: count, doc: "evaluations finished"}
  - {key: "pending", units: count, doc: "snapshots waiting to be evaluated"}
  - {key: "skipped", units: count, doc: "snapshots dropped unevaluated because the queue (queue_size) was full"}
  - {key: "rejected", units: count, doc: "snapshots whose weights did not fit the task"}
  - {key: "weights_received", units: count, doc: "actor_weights messages decoded"}
  - {key: "weights_version", units: count, doc: "newest actor_weights version received (-1: none)"}
  - {key: "evaluated_version", units: count, doc: "version of the last evaluation (-1: none)"}
  - {key: "eval_return", units: reward, doc: "mean return of the last evaluation (nan: none)"}
  - {key: "eval_robot_steps", units: transitions, doc: "robot stamp of the last evaluation's weights"}
  - {key: "robot_steps", units: transitions, doc: "training transitions seen on the transition topic"}
  - {key: "env_steps", units: transitions, doc: "learner's last reported ingested count (-1: none)"}
  - {key: "dropped/<topic>/<cause>", units: count, doc: "messages rejected by the codec"}
