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
  - {key: stage, units: enum, doc: "GT-Mb-Mf stage: 1 pre-training, 2 imitation, 3 fine-tuning"}
  - {key: stage_name, units: text, doc: "pretrain | imitation | finetune"}
  - {key: horizon, units: steps, doc: current planning horizon H}
  - {key: e_rd, units: episodes, doc: "E_rd: stage-2 episodes between horizon reductions"}
  - {key: episode, units: count, doc: training episodes finished (all sources)}
  - {key: buffer_size, units: transitions, doc: replay buffer size}
  - {key: env_steps, units: transitions, doc: training transitions observed}
  - {key: updates, units: count, doc: update() calls that trained the actor-critic}
  - {key: "<name>_loss", units: loss, doc: "latest losses: critic_loss, actor_loss or imitation_loss, dynamics_loss, reward_loss"}
  - {key: alpha, units: dimensionless, doc: "learner sac: the entropy coefficient now (alpha_loss among the losses; held in stage 2)"}
  - {key: entropy, units: nats, doc: "learner sac: -mean log pi of the last policy step's draws (the target is -dim(A))"}
  - {key: eval_return, units: reward, doc: last evaluation mean return (nan if none yet)}
  - {key: weights_version, units: count, doc: last actor_weights version published}
  - {key: lost, units: count, doc: transitions missing (gaps in seq)}
  - {key: broken_episodes, units: count, doc: episodes closed because the stream moved on (sim restart / reset)}
  - {key: refused_params, units: count, doc: parameter changes refused}
  - {key: utd, units: ratio, doc: "gradient steps per training transition, whole run (the achieved update-to-data ratio)"}
  - {key: utd_10s, units: ratio, doc: "the same over the last 10 s (inf: updates with no new data; nan: idle)"}
  - {key: inbox, units: transitions, doc: "received, not yet taken by the training thread"}
  - {key: backlog, units: count, doc: "decoupled: update() calls owed to received transitions, plus the inbox (bounded by max_owed_updates)"}
  - {key: forgiven_updates, units: count, doc: "decoupled: owed update() calls dropped over max_owed_updates (never run)"}
  - {key: weights_age_s, units: s, doc: seconds since the actor was last published}
  - {key: async_plans, units: count, doc: "plan_async: planner-thread plans delivered into the label memory (only with plan_async)"}
  - {key: overlap_plans, units: count, doc: "plan_overlap: planner calls the planner thread has made (only with plan_overlap)"}
  - {key: "dropped/<topic>/<cause>", units: count, doc: "messages rejected by the codec, see DropCounter"}
