# The shipped policy's recipe (models/qdp_policy.pt): config/train.yaml rewarded on the coverage change, on the
# coarsest physics (an 8 x 8 cloth at dt 4 ms, the longest step its stability limit allows, with a 7 cm grasp
# radius for its 9.3 cm node spacing), 4 000 environment steps. An overlay: only what differs from `base`.
# Train it: qdp_train --config config/train_8x8.yaml --run-dir runs/qdp_pnp_g8 --export models/qdp_policy.pt
base: train.yaml
qdp_train:
  ros__parameters:
    total_env_steps: 4000
    sdqn:
      reward: coverage_change    # (C(s') - C(s))/C_max; the paper's: coverage = C(s')/C_max
    sim:
      grid_per_edge: 8
      time_step_s: 0.004
      grasp_radius_m: 0.07
