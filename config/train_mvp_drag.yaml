# The MVP baseline of the drag claim (models/mvp_drag_delta_t12_1k.pt): the drag recipe (config/train_drag.yaml)
# trained by MVP (config/train_mvp.yaml's method) with the drag's duration fixed at 12 s, the median QDP's drag
# network proposes. An overlay: only what differs from `base` (MVP's other settings are its defaults, as in
# config/train_mvp.yaml).
# Train it: qdp_train --config config/train_mvp_drag.yaml --run-dir runs/mvp_drag_t12 --total-env-steps 500
base: train_drag.yaml
qdp_train:
  ros__parameters:
    method: mvp
    mvp:
      theta_value: 12.0            # the drag's duration [s]
