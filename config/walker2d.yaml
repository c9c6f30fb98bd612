# GT-Mb-Mf on Walker2d-v5: only what differs from the defaults, which follow the paper (README
# "Parameters"). Every parameter of the run, with its meaning:
#   python -m gtmbmf_ros.core.docgen --dump config/walker2d.yaml
# Use it as config/pendulum.yaml (ros2 run ... --params-file, or trainer --config).
# docs/results.md "Walker2d-v5": eval at 30k steps 217 vs DDPG (TD3, same file) 220, at 20k
# 391 vs 171 (medians, 3 seeds).
/**:
  ros__parameters:
    env_id: Walker2d-v5
    out_dir: runs/walker2d
    # the budget, and 5k random actions first as in the paper-like runs (the results ran 30k)
    total_steps: 100000
    random_steps: 5000
    model_hidden: [200, 200]  # a larger world model than the pendulum's, as on every MuJoCo task
    termination_head: true    # the planner stops adding reward after a predicted fall
    # TD3's critic with actor lr 1e-3, as on HalfCheetah: with the paper's DDPG settings every
    # seed collapsed when imitation ended (31 vs 217 at 30k steps, 3 seeds)
    twin_critic: true
    target_noise: 0.2
    policy_delay: 2
    actor_lr: 0.001
    # E_p and E_rd in env steps: the first episodes last a few steps (see config/hopper.yaml)
    pretrain_steps: 10000
    reduce_every_steps: 2000
    # the episode counts, used only if the step counts above are set to 0
    pretrain_episodes: 20
    reduce_every: 10
    plan_batch: 64            # start states labelled per imitation update: bounds the planner's cost
    # one 5-episode evaluation per 10 episodes: episodes of up to 1,000 steps are expensive
    eval_every: 10
    eval_episodes: 5
# Node-only settings (README "Parameters"): none differ from the defaults here.
/sim:
  ros__parameters: {}
/policy:
  ros__parameters: {}
