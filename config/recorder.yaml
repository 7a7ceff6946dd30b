# The rosbag2 recorder (qdp_bringup recorder_node, written with rosbags). Bag timestamps are the messages'
# own stamps (sim time). Images are large (1280 x 720 bgra8 + 32FC1 depth: 7.4 MB per frame): keep a few, small.
# The frames the report needs (the one each goal was decided on, the first after each goal) are always kept.
recorder_node:
  ros__parameters:
    bag_path: runs/bag
    storage: mcap                # mcap | sqlite3
    image_period_s: 1.0          # sim time between recorded frames (0: all)
    joint_state_period_s: 0.01   # sim time between recorded joint_states (0: every one sim_node sends)
    cloth_period_s: 0.5
    image_stride: 4              # 1280 x 720 frames stored as 320 x 180 (0.46 MB a pair); 1 keeps the raw bytes
    checkpoint_period_s: 1.0     # wall time between flushes to disk (the most a SIGKILL can lose)
    drain_s: 2.0                 # wall time recorded after Ctrl-C / SIGTERM before the bag closes (in-flight messages)
