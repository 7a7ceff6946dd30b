# The shipped policy continued on the physics the node graph runs (config/bringup.yaml over config/sim.yaml): a
# 12 x 12 cloth at dt 1 ms with a 3 cm grasp radius, the fast gripper executing. An overlay on the shipped
# policy's recipe: only what differs from `base`.
# Train it: qdp_train --config config/train_deploy.yaml --init-from models/qdp_policy.pt --run-dir runs/qdp_pnp_deploy
base: train_8x8.yaml
qdp_train:
  ros__parameters:
    total_env_steps: 4400
    workers: 1
    checkpoint_every_env_steps: 25
    sim:
      grid_per_edge: 12
      time_step_s: 0.001
      grasp_radius_m: 0.03
