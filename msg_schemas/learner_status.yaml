# Wire contract: learner status / health.
topic: learner_status
type: diagnostic_msgs/msg/DiagnosticArray
qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
publisher: learner
subscribers: [recorder]
units: mixed, see keys
doc: >
  One DiagnosticStatus (name = node fully qualified name, hardware_id = "gtmbmf")
  with level OK / WARN (drops seen) / ERROR (training halted). values are
  KeyValue strings; numbers are formatted with repr() so they round-trip.
  Published at a low rate (e.g. 1 Hz) and on stage changes. Extra keys allowed;
  drop counts appear as `dropped/<topic>/<cause>`. Remap to /diagnostics for
  rqt_runtime_monitor.
keys:
  - {key: stage, units: enum, doc: "schedule stage name (e.g. warmup, model, planning)"}
  - {key: horizon, units: steps, doc: current planning horizon}
  - {key: e_rd, units: dimensionless, doc: model rollout error estimate used by the schedule}
  - {key: episode, units: count, doc: episodes seen}
  - {key: buffer_size, units: transitions, doc: replay buffer size}
  - {key: "loss/<name>", units: loss, doc: latest losses, one key per loss}
  - {key: eval_return, units: reward, doc: last evaluation return (nan if none yet)}
  - {key: weights_version, units: count, doc: last actor_weights version published}
  - {key: "dropped/<topic>/<cause>", units: count, doc: messages rejected by the codec, see DropCounter}
