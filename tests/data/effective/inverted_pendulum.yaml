# Effective parameters of config/inverted_pendulum.yaml at c842707 (dataclass and node defaults + the file),
# written once from that commit. The same seed must keep giving the same results, so
# they are pinned literally (tests/test_params_files.py).
# The recorder's default topics gained evaluation and evaluator_status with the evaluator node.
# learner (ddpg | sac) came later; every shipped task runs ddpg.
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
    termination_head: true
    gamma: 0.99
    tau: 0.005
    actor_lr: 0.0001
    critic_lr: 0.001
    model_lr: 0.001
    batch_size: 256
    buffer_size: 1000000
    learning_starts: 256
    random_steps: 1000
    updates_per_step: 1
    model_updates_per_step: 1
    exploration_noise: 0.1
    learner: ddpg
    twin_critic: false
    target_noise: 0.0
    policy_delay: 1
    mve_horizon: 2
    num_samples: 20
    terminal_value: true
    include_policy: false
    plan_sampling: uniform
    plan_noise: 0.3
    plan_batch: 64
    algo: gtmbmf
    pretrain_episodes: 10
    horizon: 5
    reduce_every: 5
    imitation_episodes: 10
    pretrain_steps: 2000
    reduce_every_steps: 1000
    imitation_steps: 0
    env_id: InvertedPendulum-v5
    seed: 0
    total_steps: 20000
    eval_every: 1
    eval_episodes: 10
    out_dir: runs/inverted_pendulum
    checkpoint_every: 10
    resume: false
    threads: 1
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
