# Wire contract: evaluator -> anyone: one off-robot evaluation of a snapshot of actor_weights.
topic: evaluation
type: std_msgs/msg/Float64MultiArray
qos: {reliability: reliable, durability: transient_local, history: keep_last, depth: 10}
publisher: evaluator
subscribers: [recorder]
units: mixed, see segments
doc: >
  Published once per evaluation the evaluator node ran on its own simulated copy of the task
  (no robot time): `episodes` deterministic episodes of the actor in weights version
  `weights_version`, reset seeds seed + EVAL_SEED_OFFSET + i (the trainer's evaluation
  protocol). The counts are the stamps the weights got when they arrived at the evaluator:
  the robot's training transitions (counted on the transition topic) and the learner's last
  reported counts; -1 where nothing was reported yet. The same rows go to
  <out_dir>/evals_offline.csv. TRANSIENT_LOCAL depth 10: a late subscriber gets the last ten.
segments:
  - {label: eval, size: 1, units: count, doc: Evaluation index (0-based) of this evaluator.,
     validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: weights_version, size: 1, units: count, doc: actor_weights version evaluated.,
     validation: {integer: true, min: 0, max: 9007199254740992}}
  - {label: robot_steps, size: 1, units: transitions, doc: Training transitions the robot had sent when the weights arrived.,
     validation: {integer: true, min: -1, max: 9007199254740992}}
  - {label: env_steps, size: 1, units: transitions, doc: Training transitions the learner had ingested (learner_progress / weights meta).,
     validation: {integer: true, min: -1, max: 9007199254740992}}
  - {label: episode, size: 1, units: count, doc: Training episodes the learner had finished.,
     validation: {integer: true, min: -1, max: 9007199254740992}}
  - {label: eval_return, size: 1, units: reward, doc: Mean undiscounted return of the episodes., validation: {finite: true}}
  - {label: eval_std, size: 1, units: reward, doc: "Standard deviation of the returns (ddof 0, as evals.csv).", validation: {finite: true}}
  - {label: episodes, size: 1, units: count, doc: Episodes evaluated.,
     validation: {integer: true, min: 1, max: 1000}}
