# GT-Mb-Mf on HalfCheetah-v5: only what differs from the defaults, which follow the paper
# (README "Parameters"). Every parameter of the run, with its meaning:
#   python -m gtmbmf_ros.core.docgen --dump config/half_cheetah.yaml
# Use it as config/pendulum.yaml (ros2 run ... --params-file, or trainer --config).
# docs/results.md "HalfCheetah-v5": eval at 50k steps 4,373 (median, 3 seeds; target 3,500),
# DDPG with the same file (algo: ddpg, so TD3 here) 3,655 (session 3's table); rerun in
# session 20 on the same seeds: 2,844, 3,962 with planner: cem (docs/results.md "Session 20");
# at 100k 5,884. SAC as the learner, 4,343 at 50k: config/half_cheetah_sac.yaml ("Session 21").
/**:
  ros__parameters:
    env_id: HalfCheetah-v5
    out_dir: runs/half_cheetah
    total_steps: 50000        # the budget of the 3,500 target
    random_steps: 5000        # stage 1 starts with 5k random actions, as in the paper-like runs
    model_hidden: [200, 200]  # a larger world model than the pendulum's, as on every MuJoCo task
    # TD3's critic with actor lr 1e-3: 3,760 at 50k steps, the paper's DDPG settings 1,325
    # (seed 0; lr 3e-4 did worse)
    twin_critic: true
    target_noise: 0.2
    policy_delay: 2
    actor_lr: 0.001
    # the pendulum's planner, sampling around mu: K 20 uniform sequences in the 6-D action box
    # average out to standing still (the actor sat at about -10 through imitation)
    num_samples: 64
    plan_sampling: mixed
    plan_batch: 64
    # a shorter stage 1 (10 episodes = 10k steps); imitation from 10k to 25k steps (H 5 to 1)
    pretrain_episodes: 10
    reduce_every: 3
    # one 5-episode evaluation per 5,000 steps: a 1,000-step episode is expensive
    eval_every: 5
    eval_episodes: 5
# Node-only settings (README "Parameters"): none differ from the defaults here.
/sim:
  ros__parameters: {}
/policy:
  ros__parameters: {}
