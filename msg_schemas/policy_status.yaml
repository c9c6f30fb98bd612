# Wire contract: policy node health.
topic: policy_status
type: diagnostic_msgs/msg/DiagnosticArray
qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
publisher: policy
subscribers: [recorder]
units: mixed, see keys
doc: >
  One DiagnosticStatus from the policy node, published once per second; numbers are
  formatted with repr() so they round-trip.
keys:
  - {key: "weights_version", units: count, doc: "actor_weights version in use (-1: none yet, acting randomly)"}
  - {key: "actions", units: count, doc: "commands published"}
  - {key: "random_phase", units: flag, doc: "1 while acting uniformly at random (stage 1 start)"}
  - {key: "dropped/<topic>/<cause>", units: count, doc: "messages rejected by the codec"}
