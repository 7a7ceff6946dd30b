"""sim_node: the simulated Panda, cloth and table; the source of sim time.

Lockstep protocol (node.lockstep = true): after each physics step the node publishes `control/joint_state`
stamped with the new sim time t. A controller answers with a `control/torque_command` (JointState efforts)
stamped t; the node applies it to exactly one step, t -> t + dt, and publishes the next joint state. A command
with any other stamp is dropped (counted). If no valid command arrives for node.command_timeout_s of wall
time, the brakes hold the arm and sim time runs on by itself at up to node.real_time_factor (so cameras and
clocks keep going between primitives). Free-running (lockstep = false): sim time runs at real_time_factor, the
latest command is applied while younger than the timeout, then the brakes.

Topics (relative names): pub /clock, control/joint_state (every step, for the controller: the 7 arm joints),
joint_states (every node.joint_state_period_s, for everyone else: camera, recorder, viewers; the arm and the two
finger joints), cloth/points, episode; sub control/torque_command (both lockstep topics can be passed in memory
instead: `lockstep_port()`); service reset_episode (qdp_interfaces/ResetEpisode). Joints are named with
`robot.joint_prefix` (panda_joint1..7 or fr3_joint1..7, fingers <prefix>_finger_joint1/2).
The hand is franka_gripper's: actions franka_gripper/grasp, franka_gripper/move and franka_gripper/homing
(franka_msgs/action/Grasp, Move, Homing; see SimRunner.hand_grasp for what each does in the sim).
Parameters: config/sim.yaml (SimConfig) plus `node.*` (SimNodeConfig), e.g. from config/bringup.yaml.
"""

from __future__ import annotations

import time

import numpy as np
from rclpy.action import ActionServer
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState, PointCloud2

from franka_msgs.action import Grasp, Homing, Move
from qdp_common.core.robot import FINGER_OPEN_M
from qdp_common.ros import qos
from qdp_common.ros.convert import WORLD_FRAME, MessageError, time_from_ns
from qdp_common.ros.joints import joint_state_msg, torque_command_arrays
from qdp_common.ros.lockstep import LockstepPort, LockstepPublisher
from qdp_common.ros.params import declare_config, parameters_checked
from qdp_common.ros.runner import run_node
from qdp_franka_sim.core.config import SimConfig
from qdp_franka_sim.core.runner import HandAnswer, SimNodeConfig, SimRunner, ticks
from qdp_franka_sim.ros.convert import cloth_cloud_msg
from qdp_interfaces.msg import EpisodeState
from qdp_interfaces.srv import ResetEpisode


class SimNode(Node):
    """Wraps SimRunner: parameters, topics, the lockstep and idle stepping."""

    def __init__(self, **node_kwargs: object) -> None:
        # The sim is the clock: it stamps everything with its own time and does not listen to /clock.
        super().__init__("sim_node", parameter_overrides=[Parameter("use_sim_time", value=False)], **node_kwargs)
        self.sim_config = declare_config(self, SimConfig)
        self.cfg = declare_config(self, SimNodeConfig, "node.")
        parameters_checked(self)
        self.runner = SimRunner(self.sim_config)
        dt_ns = self.runner.dt_ns
        self._every = {"clock": ticks(self.cfg.clock_period_s, dt_ns),
                       "cloth": ticks(self.cfg.cloth_state_period_s, dt_ns),
                       "episode": ticks(self.cfg.episode_period_s, dt_ns),
                       "joints": ticks(self.cfg.joint_state_period_s, dt_ns)}
        self._idle_steps = ticks(self.cfg.real_time_factor * self.cfg.tick_s, dt_ns)
        self._last_command_wall = -1e9
        self._free_torque: np.ndarray | None = None
        self.dropped_commands = 0
        self.exit_code = 0
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", qos.CONTROL)
        self.control_pub = self.create_publisher(JointState, "control/joint_state", qos.CONTROL)
        self.joint_pub = self.create_publisher(JointState, "joint_states", qos.SENSOR)
        self.cloth_pub = self.create_publisher(PointCloud2, "cloth/points", qos.SENSOR)
        self.episode_pub = self.create_publisher(EpisodeState, "episode", qos.LATCHED)
        self.command_sub = self.create_subscription(JointState, "control/torque_command", self._on_command, qos.CONTROL)
        self.prefix = self.sim_config.robot.joint_prefix
        self.hand_actions = [
            ActionServer(self, Grasp, "franka_gripper/grasp", self._on_hand_grasp),
            ActionServer(self, Move, "franka_gripper/move", self._on_hand_move),
            ActionServer(self, Homing, "franka_gripper/homing", self._on_hand_homing)]
        self.create_service(ResetEpisode, "reset_episode", self._on_reset)
        self.create_timer(self.cfg.tick_s, self._on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self.cfg.start_episode:
            self._start(self.sim_config.seed)

    def close(self) -> None:
        self.runner.close()

    def lockstep_port(self) -> LockstepPort:
        """The joint-state end of the lockstep, for a container that passes it in memory (arm_container)."""
        return LockstepPort(self.control_pub.topic_name, self.command_sub.topic_name, self._on_command,
                            self._lockstep_go_local, self._lockstep_offer)

    def _lockstep_go_local(self, publisher: LockstepPublisher) -> None:
        self.destroy_publisher(self.control_pub)
        self.destroy_subscription(self.command_sub)
        self.control_pub = publisher

    def _lockstep_offer(self) -> None:
        # The state offered when the episode started went to the DDS publisher that go_local removed.
        if self.runner.episode is not None:
            self._publish_control_state()

    # --- episodes -------------------------------------------------------------------------------------
    def _start(self, seed: int) -> str:
        self.get_logger().info(f"starting episode with seed {seed} (crumpling the cloth)...")
        info = self.runner.start_episode(seed)
        self.get_logger().info(f"episode {info.episode_id}: coverage {info.initial_coverage:.3f}")
        self._publish_all()
        return info.episode_id

    def _on_reset(self, request: ResetEpisode.Request, response: ResetEpisode.Response) -> ResetEpisode.Response:
        # Crumpling takes seconds of wall time; the node does nothing else meanwhile (nothing else could move).
        try:
            response.episode_id = self._start(int(request.seed))
        except Exception as exc:
            response.success, response.message = False, f"reset with seed {request.seed} failed: {exc}"
            return response
        response.success, response.coverage = True, self.runner.episode.initial_coverage
        response.message = f"episode {response.episode_id} with seed {request.seed}"
        return response

    # --- stepping -----------------------------------------------------------------------------------
    def _on_command(self, msg: JointState) -> None:
        try:
            stamp_ns, tau = torque_command_arrays(msg, self.prefix)
        except MessageError as exc:
            self.get_logger().error(f"torque command ignored: {exc}", throttle_duration_sec=1.0)
            return
        if self.runner.episode is None:
            return
        if not self.cfg.lockstep:
            self._free_torque, self._last_command_wall = tau, time.monotonic()
        elif stamp_ns == self.runner.time_ns:
            self._last_command_wall = time.monotonic()
            self._step(tau, publish_joints=True)
        else:
            # A controller answered a state that is gone (sim time ran on while idle): stop running on by
            # ourselves and offer it the current state, so the lockstep engages on the next answer.
            self.dropped_commands += 1
            self._last_command_wall = time.monotonic()
            if stamp_ns < self.runner.time_ns:
                self._publish_control_state()

    def _on_tick(self) -> None:
        if self.runner.episode is None:
            return
        fresh = time.monotonic() - self._last_command_wall <= self.cfg.command_timeout_s
        if self.cfg.lockstep and fresh:
            return  # the controller drives time
        for i in range(self._idle_steps):
            torque = self._free_torque if (not self.cfg.lockstep and fresh) else None
            self._step(torque, publish_joints=not self.cfg.lockstep or i == self._idle_steps - 1)

    def _step(self, torque: np.ndarray | None, publish_joints: bool) -> None:
        self.runner.step(torque)
        steps = self.runner.world.step_count
        if publish_joints:
            self._publish_control_state()
        if steps % self._every["joints"] == 0:
            self._publish_joints()
        if steps % self._every["clock"] == 0:
            self.clock_pub.publish(ClockMsg(clock=time_from_ns(self.runner.time_ns)))
        if steps % self._every["cloth"] == 0:
            self._publish_cloth()
        if steps % self._every["episode"] == 0:
            self._publish_episode()

    # --- outputs -------------------------------------------------------------------------------------
    def _publish_all(self) -> None:
        self.clock_pub.publish(ClockMsg(clock=time_from_ns(self.runner.time_ns)))
        self._publish_control_state()
        self._publish_joints()
        self._publish_cloth()
        self._publish_episode()

    def _joint_state(self, finger_m: float | None = None) -> JointState:
        q, dq = self.runner.joint_state()
        return joint_state_msg(self.runner.time_ns, q, dq, self.runner.last_torque_nm, self.prefix, finger_m)

    def _publish_control_state(self) -> None:
        self.control_pub.publish(self._joint_state())

    def _publish_joints(self) -> None:
        self.joint_pub.publish(self._joint_state(FINGER_OPEN_M))

    def _publish_cloth(self) -> None:
        info = self.runner.episode
        self.cloth_pub.publish(cloth_cloud_msg(self.runner.time_ns, self.runner.vertices(),
                                               self.sim_config.physics.grid_per_edge, info.rgba))

    def _publish_episode(self) -> None:
        info = self.runner.episode
        msg = EpisodeState(episode_id=info.episode_id, seed=info.seed, coverage=self.runner.coverage(),
                           initial_coverage=info.initial_coverage, cloth_width_m=info.cloth_width_m,
                           cloth_length_m=info.cloth_length_m, physics_steps=self.runner.world.step_count,
                           physics_time_step_s=self.sim_config.physics.time_step_s)
        msg.header.stamp = time_from_ns(self.runner.time_ns)
        msg.header.frame_id = WORLD_FRAME
        self.episode_pub.publish(msg)

    # --- the hand: franka_gripper's actions --------------------------------------------------------------------
    def _on_hand_grasp(self, goal_handle) -> Grasp.Result:
        g = goal_handle.request
        return self._answer(goal_handle, Grasp, self.runner.hand_grasp(g.width, g.speed, g.force))

    def _on_hand_move(self, goal_handle) -> Move.Result:
        g = goal_handle.request
        return self._answer(goal_handle, Move, self.runner.hand_move(g.width, g.speed))

    def _on_hand_homing(self, goal_handle) -> Homing.Result:
        return self._answer(goal_handle, Homing, self.runner.hand_homing())

    def _answer(self, goal_handle, action: type, answer: HandAnswer):
        """The result franka_gripper gives: feedback with the width, then succeeded, or aborted with the error."""
        goal_handle.publish_feedback(action.Feedback(current_width=answer.width_m))
        if answer.success:
            goal_handle.succeed()
        else:
            self.get_logger().info(f"{action.__name__.lower()}: {answer.error}")
            goal_handle.abort()
        return action.Result(success=answer.success, error=answer.error)


def main(argv: list[str] | None = None) -> int:
    """Entry point of `sim_node` (`ros2 run qdp_franka_sim sim_node`)."""
    return run_node(SimNode, argv, prog="sim_node")


if __name__ == "__main__":
    raise SystemExit(main())
