# GT-Mb-Mf with SAC as the learner on the MuJoCo pendulum, the main job (make run, make
# train, the launchers' default): the settings that hold -200 best once reached (issue 17
# item 6), beyond the paper: config/pendulum.yaml's values plus seven lines.
# docs/results.md "Session 28" (2,400 steps, 10-episode eval after every episode, 18 seeds):
# first / sustained (every later eval >= -200) median 600 / 600 steps against
# DDPG's (config/pendulum.yaml with algo: ddpg) 1,200 / 1,500; holds -200 to 2,400 on 18 of
# 18 (DDPG 15); sustained later than DDPG on 1 seed of 18. Its imitation stage runs about
# 1.6x as fast as config/pendulum.yaml's on one core, 2.7x on two.
#   ROS:    python -m gtmbmf_ros.launch --params-file config/pendulum_sac.yaml
#   no ROS: python -m gtmbmf_ros.core.trainer --config config/pendulum_sac.yaml
/**:
  ros__parameters:
    env_id: gtmbmf/MujocoPendulum-v0
    out_dir: runs/pendulum_sac
    total_steps: 4000         # as config/pendulum.yaml
    # --- config/pendulum.yaml's settings (the reasons are there) ---
    pretrain_episodes: 2
    random_steps: 400
    updates_per_step: 4
    actor_lr: 0.001
    horizon: 10
    reduce_every: 1
    num_samples: 128
    plan_sampling: mixed
    plan_batch: 64
    eval_every: 2
    eval_episodes: 5
    # --- what makes -200 hold (docs/results.md, "A stable imitation stage") ---
    # SAC's actor and soft critic under every stage: with DDPG's under the same labels and
    # blend, 4 of 20 seeds held -200 later than DDPG alone, with SAC's 1 (session 13)
    learner: sac
    # the actor's loss moves from imitating the planner to SAC's own as H falls,
    # w = H / 15 (10, session 15's value: the same sustained median, later than DDPG on 3
    # of the 18 seeds, holding on 16)
    blend_horizon: 15
    # cheaper labels: one planner call per env step shared by the 4 actor updates, each
    # fitting the last 4 calls' labels, terminal value in float32 with a fused rollout
    plan_every: 4
    label_memory: 4
    plan_precision: fast
    # the planner calls on a second thread, each fitted one call late (reproducible): 1.7x
    # the imitation stage's env steps per second on two cores, the same medians over 18 seeds
    plan_overlap: true
    # the world model fitted before it plans: at one update per env step it has had 145 when
    # imitation begins, and its 10-step open-loop error on held-out random-action episodes is
    # 5x what 8 per step leave (bench/model_fit.py); 8 cost under a millisecond each
    model_updates_per_step: 8
/sim:
  ros__parameters: {}
/policy:
  ros__parameters: {}
