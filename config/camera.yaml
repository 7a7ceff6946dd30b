# The simulated Azure Kinect (qdp_perception camera_node): stream rate, resolution, encodings and stamps. The camera's
# geometry (intrinsics, lens distortion, pose) is config/camera_calibration.yaml's, in one place.
camera_node:
  ros__parameters:
    rate_hz: 2.0                 # images per second of sim time (a 1280 x 720 CPU render costs 0.2-0.3 s)
    image_scale: 1.0             # 1.0: 1280 x 720 (the Kinect's 720P colour mode); 0.5: 640 x 360
    render_arm: true             # draw the Panda, as a real camera sees it
    depth_encoding: 16UC1        # the driver's depth_to_rgb/image_raw: 16UC1 [mm] (its default) or 32FC1 [m]; 0 = no reading
    depth_stamp_offset_s: 0.004  # the depth's stamp this long after the colour's, as a device stamps its streams
    frame_id: rgb_camera_link
    sim_config: ""               # "" = config/sim.yaml (the workspace, the depth noise)
    camera_calibration: ""       # "" = config/camera_calibration.yaml
    noise_seed: 0
    robot:
      joint_prefix: panda        # joint names of joint_states (the arm drawn): panda or fr3 (franka_ros2 Jazzy)
