# GT-Mb-Mf on Hopper-v5: only what differs from the defaults, which follow the paper (README
# "Parameters"). Every parameter of the run, with its meaning:
#   python -m gtmbmf_ros.core.docgen --dump config/hopper.yaml
# Use it as config/pendulum.yaml (ros2 run ... --params-file, or trainer --config).
# docs/results.md "Hopper-v5": the paper's DDPG settings are kept (TD3's critic raised the
# median at 30k steps, 162 -> 245, but not the best seeds: 360, 1,013, 470 vs 247, 242, 410).
/**:
  ros__parameters:
    env_id: Hopper-v5
    out_dir: runs/hopper
    # the budget, and 5k random actions first as in the paper-like runs (the results ran 30k)
    total_steps: 100000
    random_steps: 5000
    model_hidden: [200, 200]  # a larger world model than the pendulum's, as on every MuJoCo task
    termination_head: true    # the planner stops adding reward after a predicted fall
    # E_p and E_rd in env steps: the first episodes last a few steps, and counted in episodes
    # imitation was over after a few hundred steps (561 - 4,106 at bf19fae)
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
