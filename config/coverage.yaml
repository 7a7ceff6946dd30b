# The camera's coverage of the cloth (qdp_perception coverage_node), as a real cell measures it: the cloth's table
# area in the image over its flat area. primitives_node's statuses take it with
# node.coverage_topic:=perception/coverage (qdp_bringup --coverage camera).
coverage_node:
  ros__parameters:
    period_s: 0.5                # measure the newest pair at most once per this much image time [s] (0: every pair)
    view_side_px: 128            # the square view the cloth is measured in [px]: the shipped policy's, as policy_node's
    cloth_flat_area_m2: 0.0      # the flat cloth's area [m^2] (its width x length); 0 = the sim's, from `episode`
    image_pair_tolerance_s: 0.01 # colour and depth are one image when their own stamps are this close [s]
    camera_calibration: ""       # the camera's pose in the robot's frame; "" = config/camera_calibration.yaml
    self_filter: true            # show the arm (from joint_states) as bare table: it is not cloth
    robot:
      joint_prefix: panda        # joint names of joint_states: panda or fr3 (franka_ros2 Jazzy)
