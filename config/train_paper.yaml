# The paper-sized training configuration, for a GPU: ASR-sized U-Net at full resolution (32-512 channels, about
# 8 M parameters), the paper's 40 000 environment steps with epsilon decaying over 20 000, the default physics of
# config/sim.yaml (16 x 16 cloth, dt 2 ms). An overlay: only what differs from `base`.
# Run: qdp_train --config config/train_paper.yaml --run-dir runs/paper (CUDA is used when present).
base: train.yaml
qdp_train:
  ros__parameters:
    total_env_steps: 40000
    updates_per_env_step: 1.0
    replay_capacity: 100000
    epsilon_decay_env_steps: 20000
    net:
      channels: [32, 64, 128, 256, 512]
      stem_stride: 1
    sdqn:
      gamma: 0.9
      learning_rate: 0.00005
    sim:
      grid_per_edge: 16
      time_step_s: 0.002
      grasp_radius_m: 0.03
