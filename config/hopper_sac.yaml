# GT-Mb-Mf with SAC as the learner on Hopper-v5: config/hopper.yaml's world model, planner and
# schedule, with SAC's actor and soft critic under every stage at SAC's usual learning rates
# (issue 17 item 4, beyond the paper). docs/results.md "Session 22: Hopper to 100k steps"
# (5 seeds): mean of the evals over the last 20k steps 748 (median) against DDPG's
# (config/hopper.yaml with algo: ddpg) 311 and SAC alone's 419, evals >= 1,000 on 4 of 5
# seeds; its final policies swing more (337 against DDPG's 410 on 100 shared starts).
#   ROS:    python -m gtmbmf_ros.launch --params-file config/hopper_sac.yaml
#   no ROS: python -m gtmbmf_ros.core.trainer --config config/hopper_sac.yaml
/**:
  ros__parameters:
    env_id: Hopper-v5
    out_dir: runs/hopper_sac
    total_steps: 100000       # as config/hopper.yaml
    # --- config/hopper.yaml's settings (the reasons are there) ---
    random_steps: 5000
    model_hidden: [200, 200]
    termination_head: true
    pretrain_steps: 10000
    reduce_every_steps: 2000
    pretrain_episodes: 20
    reduce_every: 10
    plan_batch: 64
    eval_every: 10
    eval_episodes: 5
    # --- SAC instead of the paper's DDPG ---
    # SAC's squashed Gaussian actor and twin soft Q (twin_critic: SAC has two heads either
    # way), its actor updated after every critic step, and SB3's learning rate 3e-4 for both
    # (the paper's DDPG actor lr 1e-4 is for a deterministic actor)
    learner: sac
    twin_critic: true
    actor_lr: 0.0003
    critic_lr: 0.0003
/sim:
  ros__parameters: {}
/policy:
  ros__parameters: {}
