# The paper-sized training configuration, for a GPU (same keys as config/train.yaml): ASR-sized U-Net at full
# resolution (32-512 channels, about 8 M parameters), the paper's 40 000 environment steps with epsilon decaying
# over 20 000, the default physics of config/sim.yaml (16 x 16 cloth, dt 2 ms). Run: qdp_train --config
# config/train_paper.yaml --run-dir runs/paper (CUDA is used when present).
qdp_train:
  ros__parameters:
    seed: 0
    total_env_steps: 40000
    episode_steps: 10            # the paper: 10 interactions per episode
    workers: 2                   # environment processes (one per core)
    warmup_env_steps: 64
    updates_per_env_step: 1.0    # batch-32 updates per collected step
    replay_capacity: 100000      # ~36 KB per transition at 128 px
    epsilon_start: 1.0           # the paper: 1.0 -> 0.01
    epsilon_end: 0.01
    epsilon_decay_env_steps: 20000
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
      channels: [32, 64, 128, 256, 512]
      stem_stride: 1
      crop_px: 32
      crop_channels: [8, 16, 32]
      theta_hidden: 128
      place_pick_offset: false   # true: the place decoder also sees each pixel's offset from the pick (not the paper's)
      num_theta: 5
    sdqn:
      gamma: 0.9
      learning_rate: 0.00005
      batch_size: 32
      target_update_every: 100
      reward_scale: 10.0
      reward: coverage           # the paper: C(s')/C_max; coverage_change = (C(s') - C(s))/C_max
      huber_delta: 1.0
      grad_clip_norm: 10.0
      precision: fp32            # fp32, or bf16: the update in bfloat16 autocast, faster; its one online run trained worse (README, Speed)
    sim:
      grid_per_edge: 16
      time_step_s: 0.002
      grasp_radius_m: 0.03
