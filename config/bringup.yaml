# The node graph's profile (qdp_bringup applies it to every node after the node's own YAML): the simulated
# Panda under torque control at 1 kHz in lockstep with primitives_node.
sim_node:
  ros__parameters:
    with_arm: true
    physics:
      time_step_s: 0.001       # the impedance controller's period: lockstep steps once per torque command
      grid_per_edge: 12        # a 3 cm grasp radius; fits 10 arm-mode interactions in minutes;
                               # the shipped policy's 8 x 8 training cloth (with a 7 cm grasp radius) crumples
                               # less and the policy unfolds it less with the arm (docs/simulation.md)
    node:
      lockstep: true
      command_timeout_s: 0.5   # the controller may stall this long (CPU contention) before the brakes engage
      real_time_factor: 0.5    # sim time while no goal runs (cloth settling, camera): half a core
      tick_s: 0.01
      clock_period_s: 0.01
      joint_state_period_s: 0.01
      cloth_state_period_s: 0.1
      episode_period_s: 0.5
      start_episode: true
primitives_node:
  ros__parameters:
    controller: internal        # internal: primitives_node's own law, in arm_container with sim_node; external: it
                                # streams pose targets to the robot's controller (qdp_bringup --controller external)
    node:
      control_period_s: 0.001
      state_timeout_s: 5.0      # wall time without a joint state before a running goal fails (slack for a loaded CPU)
      gripper_timeout_s: 2.0
      coverage_wait_s: 5.0      # wall time to wait for the coverage after a goal; sim_node measures it every 0.5 s of sim
                                # time, 1.7 s of wall at RTF 0.3, and two graphs on 2 cores run slower still
      status_period_s: 0.5
      coverage_topic: ""        # the statuses' coverage: "" = the sim's ground truth (episode); perception/coverage =
                                # the camera's (coverage_node), as a real cell has it (qdp_bringup --coverage camera)
