# Effective parameters of config/pendulum_sac.yaml when it was added (dataclass and node
# defaults + the file), pinned literally like the other tasks (tests/test_params_files.py).
# config/pendulum.yaml's values plus learner sac, blend_horizon 15, plan_every 4,
# label_memory 4 and plan_precision fast (docs/results.md, "Sessions 16-17"); plan_overlap
# true since session 25 ("Session 25"); model_updates_per_step 8 since session 28
# ("Session 28").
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
    model_updates_per_step: 8
    exploration_noise: 0.1
    learner: sac
    twin_critic: false
    target_noise: 0.0
    policy_delay: 1
    mve_horizon: 2
    planner: random
    num_samples: 128
    terminal_value: true
    include_policy: false
    plan_sampling: mixed
    plan_noise: 0.3
    plan_iterations: 4
    plan_elite_frac: 0.125
    plan_temperature: 0.5
    plan_std: 0.5
    plan_min_std: 0.05
    plan_warm_start: true
    plan_batch: 64
    plan_every: 4
    label_memory: 4
    plan_precision: fast
    plan_overlap: true
    algo: gtmbmf
    pretrain_episodes: 2
    horizon: 10
    reduce_every: 1
    min_horizon: 1
    blend_horizon: 15
    q_filter: false
    imitation_episodes: 10
    pretrain_steps: 0
    reduce_every_steps: 0
    imitation_steps: 0
    schedule_clock: env_steps
    env_id: gtmbmf/MujocoPendulum-v0
    seed: 0
    total_steps: 4000
    eval_every: 2
    eval_episodes: 5
    out_dir: runs/pendulum_sac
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
    decoupled: false
    weights_period_s: 1.0
    max_owed_updates: 1000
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
    lockstep: true
    publish_clock: true
    control_rate: 20.0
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
    eval_period_s: 10.0
    eval_every_versions: 0
    eval_every_steps: 0
    queue_size: 1
