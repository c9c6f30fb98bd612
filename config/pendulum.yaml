# GT-Mb-Mf on the MuJoCo pendulum with the paper's learner (DDPG): only what differs from
# the defaults, which follow the paper (README "Parameters"). Every parameter of the run, with
# its meaning: python -m gtmbmf_ros.core.docgen --dump config/pendulum.yaml
#   ROS:    python -m gtmbmf_ros.launch --params-file config/pendulum.yaml
#           ros2 run gtmbmf_ros learner --ros-args --params-file config/pendulum.yaml
#   no ROS: python -m gtmbmf_ros.core.trainer --config config/pendulum.yaml
# Tuned for sample efficiency (bench/core_bench.py, docs/results.md "Pendulum"): median steps
# to an eval of -200: 800, DDPG with the same settings (algo: ddpg) 1,600 (5 seeds); the
# paper's own settings needed 3,600 (seed 0).
/**:
  ros__parameters:
    env_id: gtmbmf/MujocoPendulum-v0  # the task (the default; named so the file says it)
    out_dir: runs/pendulum
    total_steps: 4000         # a few minutes; -200 is reached by about 800
    # stage 1: two episodes of random actions (E_p 2 x 200 steps)
    pretrain_episodes: 2
    random_steps: 400
    # UTD 4 and actor lr 1e-3 for every algo (DDPG gets the same): UTD 2 gave a ratio to
    # DDPG of 0.60, UTD 4 0.5
    updates_per_step: 4
    actor_lr: 0.001
    # a longer first horizon dropping every episode (H 5 with E_rd 1 was worse than H 10)
    horizon: 10
    reduce_every: 1
    # K 128: median steps to -200 800 vs 1,200 at K 64, 600 at K 256 (one seed > 2,000)
    num_samples: 128
    plan_sampling: mixed      # half perturbations of mu's rollout, half uniform (policy-only stalled a seed)
    plan_batch: 64            # start states labelled per update: the planner's cost (K 128 on 32 was worse)
    # evaluation: make run stays a few minutes (the benches evaluate every episode x 10)
    eval_every: 2
    eval_episodes: 5
# Node-only settings (README "Parameters"): none differ from the defaults here. Each node reads
# the /** block and its own block, e.g. `lockstep: false` under /sim for real time.
/sim:
  ros__parameters: {}
/policy:
  ros__parameters: {}
