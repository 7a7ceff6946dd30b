# The drag recipe with seed 2 (models/qdp_drag_delta_s2.pt, the network bench/reproducibility.py's reference
# holds), checkpointed every 100 steps as it was run. An overlay: only what differs from `base`.
# Train it: qdp_train --config config/train_drag_s2.yaml --run-dir runs/qdp_drag_s2 --total-env-steps 500
base: train_drag.yaml
qdp_train:
  ros__parameters:
    seed: 2
    checkpoint_every_env_steps: 100
