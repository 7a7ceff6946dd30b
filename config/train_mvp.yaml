# The MVP baseline (FlingBot's spatial value maps, qdp_policy.core.mvp) with the loop, budget, epsilon schedule
# and training physics of config/train.yaml, so the two compare at equal experience. An overlay: only what
# differs from `base` (MVP does not use `net:`).
base: train.yaml
qdp_train:
  ros__parameters:
    method: mvp
    mvp:
      image_side_px: 64            # FlingBot's input size
      rotations: 12                # 12 rotations x 5 scales, as FlingBot
      scales: [0.75, 1.0, 1.5, 2.0, 3.0]
      place_offset_px: 16          # pick-to-place distance in the warped image (0.30 m at scale 1)
      channels: [16, 32, 64]
      max_candidates: 20000        # on-cloth candidates tried in falling value until one is a valid pick
      target_transforms: 8         # random copies of the 60 used for max V'(s')
      theta_value: 0.2             # the paper's MVP: h = 0.2 m (the median QDP proposes)
