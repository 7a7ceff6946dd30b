# Training QDP (qdp_policy.tools.train, `qdp_train`): the SDQN's hyper-parameters, the network size, the action the
# theta-net chooses, and the training-time physics. Loaded strictly (qdp_policy.core.train_config); every
# checkpoint records the config it was trained with. Sized for a 2-core CPU machine; see docs/training.md
# for the paper-sized settings (config/train_paper.yaml) and why each value was chosen.
qdp_train:
  ros__parameters:
    seed: 0
    total_env_steps: 3000
    episode_steps: 10            # the paper: 10 interactions per episode
    workers: 2                   # environment processes (one per core)
    warmup_env_steps: 64
    updates_per_env_step: 4.0    # batch-32 updates per collected step
    replay_capacity: 50000       # ~36 KB per transition at 128 px
    epsilon_start: 1.0           # the paper: 1.0 -> 0.01
    epsilon_end: 0.01
    epsilon_decay_env_steps: 1000
    theta_epsilon: 0.0           # chance a greedy move's theta alone is drawn at random (0: the paper's joint exploration)
    theta_branches: 0.0          # chance an episode's first move also runs every other theta from its rebuilt start (0: none)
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
      theta_sees_place: false    # true: the theta-net also sees the chosen place (its crop, offset and Q2; not the paper's)
      # num_theta (the theta-net's outputs) is derived from the action: one per value of its parameter
    sdqn:
      gamma: 0.5
      learning_rate: 0.0001
      batch_size: 32
      target_update_every: 100
      reward_scale: 10.0
      reward: coverage           # the paper: C(s')/C_max; coverage_change = (C(s') - C(s))/C_max
      huber_delta: 1.0
      grad_clip_norm: 10.0
      precision: fp32            # fp32, or bf16: the update in bfloat16 autocast, faster; its one online run trained worse
    starts:                      # training episodes' fresh cloths (qdp_policy.core.train_config.StartsConfig)
      size_presets: [normal]     # drawn uniformly per episode: normal | large | towel | napkin | chequered_rag
      folded_fraction: 0.0       # chance a cloth starts flat with one corner folded over it instead of crumpled
    sim:
      grid_per_edge: 12
      time_step_s: 0.0025
      grasp_radius_m: 0.045
