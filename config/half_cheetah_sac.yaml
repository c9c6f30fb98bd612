# GT-Mb-Mf with SAC as the learner on HalfCheetah-v5: config/half_cheetah.yaml's world model,
# planner and schedule, with SAC's actor and soft critic under every stage (issue 17 items 2
# and 5, beyond the paper). docs/results.md "Session 21": eval at 50k steps 4,784 / 4,047 /
# 4,343 (median 4,343, seeds 0-2; target 3,500, issue 17's 5,500 missed) against
# config/half_cheetah.yaml's 2,844 (cem: 3,962) and SB3 SAC's 3,506 (rl-zoo, seed 0);
# "Session 26": our SAC alone with these settings (no model, no imitation) 4,121 (median of 3),
# so most of the lead over SB3 SAC is SAC's settings, the imitation stage's share about 5 %.
#   ROS:    python -m gtmbmf_ros.launch --params-file config/half_cheetah_sac.yaml
#   no ROS: python -m gtmbmf_ros.core.trainer --config config/half_cheetah_sac.yaml
/**:
  ros__parameters:
    env_id: HalfCheetah-v5
    out_dir: runs/half_cheetah_sac
    total_steps: 50000        # as config/half_cheetah.yaml
    # --- config/half_cheetah.yaml's settings (the reasons are there) ---
    random_steps: 5000
    model_hidden: [200, 200]
    actor_lr: 0.001
    num_samples: 64
    plan_sampling: mixed
    plan_batch: 64
    pretrain_episodes: 10
    reduce_every: 3
    eval_every: 5
    eval_episodes: 5
    # --- SAC instead of TD3 ---
    # SAC's squashed Gaussian actor and twin soft Q (twin_critic: SAC has two heads either
    # way; TD3's target_noise, which SAC does not read, and policy_delay 2 left out: SAC
    # updates its actor after every critic step, as SB3's).
    # Its actor keeps climbing through imitation (2,280 at 25k on seed 0) where the TD3 actor
    # of config/half_cheetah.yaml falls back near 0 at the end of imitation (28-353 at 25k)
    learner: sac
    twin_critic: true
/sim:
  ros__parameters: {}
/policy:
  ros__parameters: {}
