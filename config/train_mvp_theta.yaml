# The MVP baseline of the claim "QDP beats the best fixed theta": config/train_theta.yaml's starts (every size
# preset, one in five folded), physics and budget, trained by MVP (config/train_mvp.yaml's method) with the lift
# height fixed at 0.2 m, the best fixed height searched on the train_mixed cloths (results/theta_search_mixed).
# An overlay: only what differs from `base` (MVP's other settings are its defaults, as in config/train_mvp.yaml;
# MVP's height is fixed, so it has no theta_epsilon; it does not use net:).
# Train it: qdp_train --config config/train_mvp_theta.yaml --run-dir runs/mvp_theta --total-env-steps 3000 --export models/mvp_theta.pt
base: train_theta.yaml
qdp_train:
  ros__parameters:
    method: mvp
    theta_epsilon: 0.0
    mvp:
      theta_value: 0.2             # the lift height [m]
