# The drag recipe (models/qdp_drag_delta_1k.pt, qdp_drag_delta_s2.pt; docs/results.md, the drag claim):
# config/train.yaml with the drag learning its duration, rewarded on the coverage change, epsilon decaying over
# 600 steps, one environment worker. An overlay: only what differs from `base`.
# Train it: qdp_train --config config/train_drag.yaml --run-dir runs/qdp_drag --total-env-steps 500
base: train.yaml
qdp_train:
  ros__parameters:
    workers: 1
    epsilon_decay_env_steps: 600
    checkpoint_every_env_steps: 50
    action:
      primitive: drag
      parameter: duration_s      # 10-15 s: the theta-net has 6 outputs
    sdqn:
      reward: coverage_change    # (C(s') - C(s))/C_max
