# GT-Mb-Mf on a real-time robot (pendulum at 50 Hz): the shipped pendulum settings (only what
# differs from the defaults, as config/pendulum.yaml) plus the real-time choices of
# docs/realtime.md: no evaluation episodes on the robot (eval_every 0: they would take most of
# its time), the evaluator node scores the actor on a simulated copy instead; the schedule
# counted in the learner's updates and cheaper imitation labels.
#   python -m gtmbmf_ros.launch --params-file config/pendulum_realtime.yaml evaluator:=true
/**:
  ros__parameters:
    # --- the shipped pendulum config (config/pendulum.yaml) ---
    actor_lr: 0.001
    random_steps: 400
    updates_per_step: 4
    num_samples: 128
    plan_sampling: mixed
    plan_batch: 64
    pretrain_episodes: 2
    horizon: 10
    reduce_every: 1
    total_steps: 4000           # training transitions = 80 robot-seconds at 50 Hz
    # --- real time ---
    eval_every: 0               # no evaluation episodes on the robot (the evaluator
                                # node runs eval_episodes, default 10, on a sim copy)
    # the learner falls behind a 50 Hz robot: spend its compute where it counts
    # (docs/results.md, issue 16 item 4b, 5 seeds: -200 within 60 robot-seconds on 3 with
    # these lines, on 2 with plan_every + plan_precision alone, on none without them;
    # label_memory moved the median from 56.5 to 47.5 robot-seconds)
    schedule_clock: updates     # stages count transitions the learner trained on, not the
                                # robot's episodes (which ran imitation out in 10 updates each)
    pretrain_steps: 400         # = pretrain_episodes 2 x 200 steps, on that clock
    reduce_every_steps: 200     # = reduce_every 1 episode, on that clock
    plan_every: 4               # one plan per update(), its labels for the 4 actor steps (4x)
    plan_precision: fast        # the exact planner's labels up to ties, 1.5x faster
    label_memory: 4             # each actor step fits the last 4 plans' labels: as many
                                # distinct labels as one plan per actor step, at no cost
    blend_horizon: 10           # below H 10 the actor's loss moves from imitation towards
                                # DDPG's: with plan_async the learner reaches H 7-5 within a
                                # minute, where plain imitation fell below -200 on 43 % of the
                                # evals after a first crossing, with the blend on 19 %
    out_dir: runs/pendulum_realtime

/sim:
  ros__parameters:
    lockstep: false             # real time: the robot steps whatever the learner does
    control_rate: 50.0          # Hz, zero-order hold between commands
/evaluator:
  ros__parameters:
    eval_period_s: 0.0          # robot time, not wall time, decides
    eval_every_steps: 250       # every 5 robot-seconds at 50 Hz
/learner:
  ros__parameters:
    decoupled: true             # the robot does not wait: transitions go to the buffer on arrival,
                                # updates run at the learner's pace (at most one per transition)
    plan_async: true            # imitation labels planned on a second thread: an update never
                                # waits for the planner (3x the stage-2 updates on 2 cores)
