# Effective parameters of config/lunar_lander.yaml when the task was added (dataclass and node
# defaults + the file). The same seed must keep giving the same results, so they are pinned
# literally (tests/test_params_files.py).
/**:
  ros__parameters:
    actor_hidden:
    - 256
    - 256
    critic_hidden:
    - 256
    - 256
    model_hidden:
    - 200
    - 200
    termination_head: true
    gamma: 0.99
    tau: 0.005
    actor_lr: 0.001
    critic_lr: 0.001
    model_lr: 0.001
    batch_size: 256
    buffer_size: 1000000
    learning_starts: 256
    random_steps: 10000
    updates_per_step: 1
    model_updates_per_step: 1
    exploration_noise: 0.1
    learner: ddpg
    twin_critic: true
    target_noise: 0.2
    policy_delay: 2
    mve_horizon: 2
    num_samples: 64
    terminal_value: true
    include_policy: false
    plan_sampling: mixed
    plan_noise: 0.3
    plan_batch: 64
    plan_every: 1
    plan_precision: exact
    algo: gtmbmf
    pretrain_episodes: 100
    horizon: 5
    reduce_every: 20
    imitation_episodes: 10
    pretrain_steps: 20000
    reduce_every_steps: 5000
    imitation_steps: 0
    env_id: LunarLanderContinuous-v3
    seed: 0
    total_steps: 200000
    eval_every: 10
    eval_episodes: 10
    out_dir: runs/lunar_lander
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
