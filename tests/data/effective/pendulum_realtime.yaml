# Effective parameters of config/pendulum_realtime.yaml when it was added (dataclass and node
# defaults + the file), pinned literally like the other tasks (tests/test_params_files.py).
# The recorder's default topics gained evaluation and evaluator_status with the evaluator node.
# learner (ddpg | sac) came later; every shipped task runs ddpg.
# Session 9 changed it on purpose: schedule_clock updates (new), pretrain_steps 400,
# reduce_every_steps 200, plan_every 4, plan_precision fast (real-time runs are not
# seed-deterministic; the measurements behind it: docs/results.md, issue 16 item 4b).
# Session 10: label_memory 4 (new). Session 24: the learner's plan_async true (new) and
# blend_horizon 10.
/**:
  ros__parameters:
    actor_hidden:
    - 256
    - 256
    critic_hidden:
    - 256
    - 256
    model_hidden:
    - 128
    termination_head: false
    gamma: 0.99
    tau: 0.005
    actor_lr: 0.001
    critic_lr: 0.001
    model_lr: 0.001
    batch_size: 256
    buffer_size: 1000000
    learning_starts: 256
    random_steps: 400
    updates_per_step: 4
    model_updates_per_step: 1
    exploration_noise: 0.1
    learner: ddpg
    twin_critic: false
    target_noise: 0.0
    policy_delay: 1
    mve_horizon: 2
    num_samples: 128
    terminal_value: true
    include_policy: false
    plan_sampling: mixed
    plan_noise: 0.3
    plan_batch: 64
    plan_every: 4
    label_memory: 4
    blend_horizon: 10
    plan_precision: fast
    algo: gtmbmf
    pretrain_episodes: 2
    horizon: 10
    reduce_every: 1
    imitation_episodes: 10
    pretrain_steps: 400
    reduce_every_steps: 200
    imitation_steps: 0
    schedule_clock: updates
    env_id: gtmbmf/MujocoPendulum-v0
    seed: 0
    total_steps: 4000
    eval_every: 0
    eval_episodes: 10
    out_dir: runs/pendulum_realtime
    checkpoint_every: 10
    resume: false
    overwrite: false
    threads: 1
    device: auto
/learner:
  ros__parameters:
    sources:
    - ''
    weights_every: 10
    decoupled: true
    plan_async: true
    weights_period_s: 1.0
    status_period: 1.0
    prefill_bags: []
    inbox_size: 100000
    exit_when_done: true
    max_abs_value: 1000000.0
    stage: 1
/policy:
  ros__parameters:
    explore: true
    policy_seed: 12345
    wait_for_weights: true
/sim:
  ros__parameters:
    lockstep: false
    publish_clock: true
    control_rate: 50.0
    max_lag: 1
    wait_for_learner: true
    wait_for_recorder: false
    resync_after: 5.0
    resend_after: 0.5
/recorder:
  ros__parameters:
    record_dir: bags
    run_id: ''
    split: episode
    topics:
    - observation
    - command
    - reward
    - joint_states
    - transition
    - episode
    - actor_weights
    - learner_status
    - learner_progress
    - sim_status
    - policy_status
    - evaluation
    - evaluator_status
    - /clock
    - /parameter_events
    stamp: auto
    close_grace_s: 0.5
    route_delay_s: 1.0
    flush_period_s: 1.0
    repeat_latched: false
/evaluator:
  ros__parameters:
    eval_period_s: 0.0
    eval_every_versions: 0
    eval_every_steps: 250
    queue_size: 1
