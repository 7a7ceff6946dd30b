# The deployed policy (qdp_policy policy_node): which checkpoint, when the episode ends.
policy_node:
  ros__parameters:
    checkpoint: models/qdp_policy.pt   # written by qdp_train --export (docs/training.md); relative to the repository
    device: ""                         # "" = cuda if available, else cpu
    max_interactions: 10
    target_coverage: 0.95              # stop early once the camera's coverage reaches this
    cloth_flat_area_m2: 0.0            # the flat cloth's area [m^2] (its width x length); 0 = the sim's, from `episode`
    stop_on_value: true                # stop when no move is expected to help: the decided move's Q3 < threshold
    stop_q_threshold: -2.06            # chosen for models/qdp_policy.pt on training cloths (models/README.md)
    history_wait_s: 1.0                # wall time for the status history to arrive (resuming after a restart)
    exit_when_done: true               # exit 0 at the end of the episode (ends a bring-up run)
    min_move_m: 0.0                    # floor on the pick-to-place distance [m], 0 = none
    place_margin_m: 0.0                # places keep this far inside the workspace's edge [m], 0 = none
    image_pair_tolerance_s: 0.01       # colour and depth are one image when their own stamps are this close [s]
    camera_calibration: ""             # the camera's pose in the robot's frame; "" = config/camera_calibration.yaml
    self_filter: true                  # show the arm (from joint_states) as bare table in the policy's view
    robot:
      joint_prefix: panda              # joint names of joint_states (self-filter): panda or fr3 (franka_ros2 Jazzy)
