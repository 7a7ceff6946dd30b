# The camera's calibration: the one source of its geometry. The sim's camera (qdp_perception camera_node, and the
# training and evaluation renders) takes its intrinsics, lens distortion and pose from here; policy_node takes the
# camera's pose in the robot's frame from here (on a real cell: the result of your hand-eye calibration) and the
# intrinsics and distortion from the driver's camera_info. Every key is required (qdp_common.core.camera).
camera_calibration:
  width_px: 1280               # the Azure Kinect's 720P colour mode
  height_px: 720
  fx_px: 605.0                 # focal lengths [px]
  fy_px: 605.0
  cx_px: 640.0                 # principal point [px]; pixel i covers [i, i+1), so the image centre is W/2, H/2
  cy_px: 360.0
  distortion_model: rational_polynomial   # as the Azure Kinect ROS driver's camera_info
  # k1 k2 p1 p2 k3 k4 k5 k6 (OpenCV's rational model), the size of an Azure Kinect colour camera's factory
  # calibration: 9 px at the middle of the top edge, 28-32 px at the corners. All 0: a pinhole camera.
  distortion: [0.8093, -2.9449, 0.00065, -0.00029, 1.6399, 0.6855, -2.7697, 1.5645]
  T_base_camera:               # the colour camera's optical frame (z along the view, x right, y down) in the base frame
    xyz_m: [0.51, 0.0, 1.0]    # 1 m above the table, over the workspace's centre
    quaternion_xyzw: [0.70710678, -0.70710678, 0.0, 0.0]   # looking straight down, image up = base +x
