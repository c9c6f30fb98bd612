# Wire contract: learner -> policy actor weights (variable layout, see gtmbmf_ros/wire/weights.py).
topic: actor_weights
type: std_msgs/msg/Float64MultiArray
qos: {reliability: reliable, durability: transient_local, history: keep_last, depth: 1}
publisher: learner
subscribers: [policy]
units: network parameters (dimensionless)
codec: weights                  # variable layout; TopicSchema.encode/decode delegate to wire.weights
doc: >
  Latest actor parameters. TRANSIENT_LOCAL depth 1: a policy that starts late
  still receives the latest version. No pickle: everything is doubles plus
  layout labels. Segment order:
    1. `version` (size 1): non-negative integer, increases with each publish.
    2. meta segments, label `meta/<key>:<kind>`; kind is `int` or `float`
       (size 1), `vec` (float vector) or `ivec` (integer vector). The actor needs
       obs_dim:int, act_dim:int, hidden:ivec, act_low:vec, act_high:vec;
       gaussian:int (optional, 0 or 1): 1 is SAC's squashed Gaussian actor, whose
       last layer gives A means then A log stds (explore: sample it; evaluate:
       the mean action).
    3. one segment per tensor, label `<name>:<d0>x<d1>...` (shape; `<name>:`
       for a 0-d tensor), size = product of the shape, row-major (C order).
       <name> matches [A-Za-z0-9_.]+ (torch state_dict keys).
  The receiver rejects the whole message (WireError) if any check fails.
segments:
  - {label: version, size: 1, units: count, doc: Weights version., validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: "meta/<key>:<kind>", size: variable, units: mixed, doc: Actor rebuild metadata (see doc)., validation: {finite: true}}
  - {label: "<name>:<shape>", size: variable, units: parameter, doc: One tensor per segment., validation: {finite: true}}
limits:
  max_total: 8000000            # doubles (64 MB) in the whole message
  max_segments: 1024
  max_ndim: 8
  max_label_len: 256
