# Effective parameters of config/hopper_sac.yaml when it was added (dataclass and node
# defaults + the file), pinned literally like the other tasks (tests/test_params_files.py).
# config/hopper.yaml's values with learner sac, twin_critic true, actor and critic lr 3e-4
# (docs/results.md, "Session 22: Hopper to 100k steps").
/**:
  ros__parameters:
    actor_hidden:
    - 256
    - 256
    critic_hidden:
    - 256
    - 256
    critic_layer_norm: false
    model_hidden:
    - 200
    - 200
    termination_head: true
    gamma: 0.99
    tau: 0.005
    actor_lr: 0.0003
    critic_lr: 0.0003
    model_lr: 0.001
    batch_size: 256
    buffer_size: 1000000
    learning_starts: 256
    random_steps: 5000
    updates_per_step: 1
    model_updates_per_step: 1
    exploration_noise: 0.1
    learner: sac
    twin_critic: true
    target_noise: 0.0
    policy_delay: 1
    mve_horizon: 2
    planner: random
    num_samples: 20
    terminal_value: true
    include_policy: false
    plan_sampling: uniform
    plan_noise: 0.3
    plan_iterations: 4
    plan_elite_frac: 0.125
    plan_temperature: 0.5
    plan_std: 0.5
    plan_min_std: 0.05
    plan_warm_start: true
    plan_batch: 64
    plan_every: 1
    label_memory: 1
    plan_precision: exact
    plan_rescore: 0
    algo: gtmbmf
    pretrain_episodes: 20
    horizon: 5
    reduce_every: 10
    min_horizon: 1
    blend_horizon: 0
    q_filter: false
    imitation_episodes: 10
    pretrain_steps: 10000
    reduce_every_steps: 2000
    imitation_steps: 0
    schedule_clock: env_steps
    env_id: Hopper-v5
    seed: 0
    total_steps: 100000
    eval_every: 10
    eval_episodes: 5
    out_dir: runs/hopper_sac
    checkpoint_every: 10
    resume: false
    overwrite: false
    threads: 1
    device: auto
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
/policy:
  ros__parameters:
    explore: true
    policy_seed: 12345
    wait_for_weights: true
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
