# The primitives (qdp_primitives): the discrete parameter sets the policy chooses from, the fixed motions
# around each primitive, and the Pinocchio Cartesian impedance controller. Loaded by the executor, the
# benchmarks and primitives_node (qdp_primitives.core.load.load_primitives_config).
primitives_node:
  ros__parameters:
    primitives:
      lift_heights_m: [0.1, 0.2, 0.3, 0.4, 0.5]          # pick-and-place h
      durations_s: [10.0, 11.0, 12.0, 13.0, 14.0, 15.0]  # pick-and-place and drag t, pick to place
      mid_speeds_mps: [0.08, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5]  # dynamic semicircle speed at its mid-point
      grasp_height_m: 0.005
      approach_height_m: 0.10
      approach_speed_mps: 0.25
      min_dynamic_distance_m: 0.04
      settle_s: 1.0
    impedance:
      translational_stiffness_n_per_m: 1500.0
      rotational_stiffness_nm_per_rad: 100.0
      damping_ratio: 1.0
      mass_scaled_damping: true        # D = 2 zeta sqrt(K Lambda_ii); false: franka_ros2's D = 2 sqrt(K)
      nullspace_stiffness: 10.0
      acceleration_feedforward: true
      bias_acceleration_compensation: true
      torque_limits_nm: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
      torque_rate_limit_nm_per_s: 1000.0
      max_tracking_error_m: 0.05
      joint_limit_margin_rad: 0.05
      joint_limit_zone_rad: 0.15       # a spring-damper pushes a joint back this close to its limit
      joint_limit_stiffness_nm_per_rad: 300.0
      joint_tracking_bandwidth_rad_s: 10.0  # joint-space moves (home after each goal, recovery)
    robot:
      joint_prefix: panda              # joint names read: panda (panda_joint1..7) or fr3 (franka_ros2 Jazzy)
    controller: internal               # internal: this node's law, torques at 1 kHz; external: stream pose targets
    reference:                         # external mode's stream to the robot's Cartesian controller
      topic: /cartesian_impedance_example_controller/equilibrium_pose  # franka_ros2's example controller
      state_topic: joint_states        # the robot's joint states (by name); they pace the stream
      rate_hz: 100.0                   # targets per second of robot time (at most the joint state rate)
      stiffness_n_per_m: 1500.0        # the robot controller's K, damping ratio and law: the lead is
      damping_ratio: 1.0               # K^-1 (D v + Lambda a), its lag
      mass_scaled_damping: true
      lead: true
      max_gap_s: 0.5                   # robot time without a target before the goal fails (stream stalled)
