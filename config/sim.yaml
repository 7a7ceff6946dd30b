# The PyBullet simulator (qdp_franka_sim): table, cloth with domain randomisation, physics, crumpling,
# grasp model, camera. Loaded by training/evaluation/benchmarks (qdp_franka_sim.core.load.load_sim_config)
# and by sim_node. Units are in the names; ranges are [low, high], sampled uniformly per episode.
sim_node:
  ros__parameters:
    seed: 0
    with_arm: false            # true: the Panda under torque control holds the cloth; false: fast gripper
    cloth:
      size_preset: normal      # normal | large | towel | napkin | chequered_rag
      mass_kg: [0.15, 0.30]
      stretch_stiffness: [60.0, 100.0]  # structural/shear springs [N/m]; softer cloth soaks up the dynamics
      bend_stiffness: [0.05, 0.3]       # bending springs [N/m]; above ~0.3 folds spring back open
      damping: [0.01, 0.05]             # spring damping [N s/m]
      friction: [0.5, 1.0]
      colour_hue: [0.0, 1.0]
      colour_saturation: [0.4, 0.9]
      colour_value: [0.5, 0.95]
    physics:
      grid_per_edge: 16        # cloth vertices per edge
      time_step_s: 0.002
      collision_margin_m: 0.004
      self_collision: false
      stability_limit: 0.7     # max stretch_stiffness * dt^2 / node mass (1.0 is the linear bound)
      guard_max_abs_m: 2.0
      guard_max_step_s: 0.25
      guard_every_n_steps: 10
    crumple:
      repetitions: [1, 2]
      lift_factor: 1.5         # lift height / longer cloth edge (the cloth must hang free)
      lift_speed_mps: 0.8
      drop_offset_m: 0.12
      settle_s: 1.5
      drape_m: 0.2             # sideways travel while laying the cloth down
      release_height_m: 0.05
    gripper:
      grasp_radius_m: 0.03
    camera:                    # its geometry (intrinsics, distortion, pose) is config/camera_calibration.yaml's
      policy_side_px: 128      # the policy's view: the centred square crop, resized
      depth_noise_std_m: 0.0   # Gaussian noise camera_node adds to the depth [m]
    # workspace: set in no YAML. The sim, primitives_node's goal validation and policy_node all take the defaults
    # of qdp_common/workspace.py (the TCP's box and reach), so they cannot differ (tests/test_infra_workspace.py).
    aero:                      # air drag on the cloth's faces (PyBullet's deformable world has none; core/aero.py)
      enabled: false           # about 2x the cost of a physics step; needs >= 7e-4 kg per cloth node
      air_density_kg_m3: 1.2
      normal_drag_coefficient: 1.2      # flat plate broadside to the flow
      tangential_drag_coefficient: 0.02 # skin friction
      carrier_mass_fraction: 0.1        # node mass share on the anchored carrier bodies the drag acts on
      guard_max_speed_mps: 20.0         # a faster node is an explosion
    robot:
      joint_prefix: panda      # joint names published: panda (panda_joint1..7) or fr3 (franka_ros2 Jazzy)
