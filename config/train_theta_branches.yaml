# train_theta.yaml with the simulator's counterfactuals: every episode's first move also runs with each other lift
# height from its start rebuilt from its seed (theta_branches), so Q3 learns every height's outcome from the same
# state and place instead of only the one taken. Each branch is a primitive run and counts as an environment step.
# Continue qdp_theta with it: qdp_train --config config/train_theta_branches.yaml --init-from models/qdp_theta.pt
#   --total-env-steps 4000 --run-dir runs/qdp_theta_branches --export models/qdp_theta_branches.pt
base: train_theta.yaml
qdp_train:
  ros__parameters:
    theta_branches: 1.0
