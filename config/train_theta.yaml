# QDP trained where its parameter matters (issue: choosing the lift height per state pays): the shipped recipe
# (train_8x8.yaml, the 8 x 8 physics, the coverage-change reward, 4 000 environment steps) with
# - starts of every size preset, one in five folded (bench/adaptation_headroom.py measured the headroom of h on
#   crumpled starts of every size and on the policy's own states; folded starts add the shape it had least on);
# - per-sub-action exploration: a greedy move's height alone is drawn at random 30 % of the time, for the whole run;
# - a theta-net that sees the chosen place (its crop, offset and Q2 value; not the paper's, whose theta-net
#   sees the whole Q2 map and so values every height on whatever place it imagines).
# Train it: qdp_train --config config/train_theta.yaml --run-dir runs/qdp_theta --export models/qdp_theta.pt
base: train_8x8.yaml
qdp_train:
  ros__parameters:
    theta_epsilon: 0.3
    net:
      theta_sees_place: true
    starts:
      size_presets: [normal, large, towel, napkin, chequered_rag]
      folded_fraction: 0.2
