# GT-Mb-Mf on LunarLanderContinuous-v3 (gymnasium's Box2D lander, the paper's fifth task; the
# package's box2d extra): only what differs from the defaults, which follow the paper (README
# "Parameters"). Every parameter of the run, with its meaning:
#   python -m gtmbmf_ros.core.docgen --dump config/lunar_lander.yaml
# Use it as config/pendulum.yaml (ros2 run ... --params-file, or trainer --config).
# Solved = an eval return of 200 (docs/results.md "LunarLanderContinuous-v3"). The values
# below are carried over from the tuned tasks (named at each); none was tuned on the lander.
/**:
  ros__parameters:
    env_id: LunarLanderContinuous-v3
    out_dir: runs/lunar_lander
    total_steps: 200000       # the budget of the results protocol (returns at 50k, 100k, 200k)
    # 10k random actions first, as rl-zoo's SAC/TD3 lander settings (learning_starts 10000):
    # random episodes crash after ~100 steps, so this is ~100 crashes and a few hovers
    random_steps: 10000
    model_hidden: [200, 200]  # 8-D state with leg contacts: the MuJoCo tasks' larger world model
    termination_head: true    # crash and landing end episodes: no imagined reward after either
    # TD3's critic with actor lr 1e-3, as HalfCheetah and Walker2d (DDPG's single critic
    # over-estimates on both)
    twin_critic: true
    target_noise: 0.2
    policy_delay: 2
    actor_lr: 0.001
    # the pendulum / HalfCheetah planner: K 64 sequences, half around mu's own rollout
    num_samples: 64
    plan_sampling: mixed
    plan_batch: 64            # start states labelled per imitation update: bounds the planner's cost
    # E_p and E_rd in env steps, as Hopper: episodes last from ~70 steps (a crash) to 1,000
    # (a hover), so an episode count says little; imitation from 20k to 45k steps (H 5 to 1)
    pretrain_steps: 20000
    reduce_every_steps: 5000
    # the episode counts, used only if the step counts above are set to 0
    pretrain_episodes: 100
    reduce_every: 20
    # one 10-episode evaluation per 10 training episodes: solved is a mean over episodes, and
    # Box2D episodes are cheap next to the updates
    eval_every: 10
# Node-only settings (README "Parameters"): none differ from the defaults here.
/sim:
  ros__parameters: {}
/policy:
  ros__parameters: {}
