# The shipped policy's recipe (models/qdp_policy.pt, since session 14): config/train.yaml rewarded on the
# coverage change, on the coarsest physics (an 8 x 8 cloth at dt 4 ms, the longest step its stability limit
# allows, with a 7 cm grasp radius for its 9.3 cm node spacing), 4 000 environment steps. Only those five values
# differ from config/train.yaml. The shipped run did its first 2 000 steps in session 9 (that policy is
# models/qdp_policy_8x8_2k.pt) and was resumed to 4 000 in session 13; epsilon reaches its end at step 1 000, so
# the schedule is the one a straight run gets. tests/test_policy_checkpoint.py checks that this file is the config
# the shipped checkpoint records. Train it: qdp_train --config config/train_8x8.yaml --run-dir runs/qdp_pnp_g8
qdp_train:
  ros__parameters:
    seed: 0
    total_env_steps: 4000
    episode_steps: 10            # the paper: 10 interactions per episode
    workers: 2                   # environment processes (one per core)
    warmup_env_steps: 64
    updates_per_env_step: 4.0    # batch-32 updates per collected step
    replay_capacity: 50000       # ~36 KB per transition at 128 px
    epsilon_start: 1.0           # the paper: 1.0 -> 0.01
    epsilon_end: 0.01
    epsilon_decay_env_steps: 1000
    checkpoint_every_env_steps: 100
    weight_sync_every_updates: 20
    device: ""                   # "" = CUDA when available, else CPU
    torch_threads: 1
    action:
      primitive: pick_and_place  # pick_and_place | drag | dynamic
      parameter: lift_height_m   # lift_height_m | duration_s (P-n-P), duration_s (drag), mid_speed_mps (dynamic)
      fixed_duration_s: 10.0
      fixed_lift_height_m: 0.2
    net:
      architecture: unet         # unet (QDP) | f2f | mvp
      image_side_px: 128
      channels: [16, 32, 64]
      stem_stride: 4
      crop_px: 32
      crop_channels: [8, 16, 32]
      theta_hidden: 128
      place_pick_offset: false   # true: the place decoder also sees each pixel's offset from the pick (not the paper's)
      num_theta: 5
    sdqn:
      gamma: 0.5
      learning_rate: 0.0001
      batch_size: 32
      target_update_every: 100
      reward_scale: 10.0
      reward: coverage_change    # (C(s') - C(s))/C_max; the paper's: coverage = C(s')/C_max
      huber_delta: 1.0
      grad_clip_norm: 10.0
      precision: fp32            # fp32, or bf16: the update in bfloat16 autocast, faster; its one online run trained worse (README, Speed)
    sim:
      grid_per_edge: 8
      time_step_s: 0.004
      grasp_radius_m: 0.07
