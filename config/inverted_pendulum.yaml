# GT-Mb-Mf on InvertedPendulum-v5: only what differs from the defaults, which follow the paper
# (README "Parameters"). Every parameter of the run, with its meaning:
#   python -m gtmbmf_ros.core.docgen --dump config/inverted_pendulum.yaml
# Use it as config/pendulum.yaml (ros2 run ... --params-file, or trainer --config).
# docs/results.md "InvertedPendulum-v5": steps to an eval of 950: 4,466 (median, 3 seeds);
# DDPG, MPC and the episode-counted schedule do not get there by 10k steps.
/**:
  ros__parameters:
    env_id: InvertedPendulum-v5
    out_dir: runs/inverted_pendulum
    termination_head: true    # the planner stops adding reward after a predicted fall
    # E_p and E_rd in env steps: the first episodes last a few steps, and counted in episodes
    # imitation ran from step 70 to 325 on an untrained world model (never reached 950)
    pretrain_steps: 2000
    reduce_every_steps: 1000
    # the episode counts, used only if the step counts above are set to 0
    pretrain_episodes: 10
    reduce_every: 5
    plan_batch: 64            # start states labelled per imitation update: bounds the planner's cost
# Node-only settings (README "Parameters"): none differ from the defaults here.
/sim:
  ros__parameters: {}
/policy:
  ros__parameters: {}
