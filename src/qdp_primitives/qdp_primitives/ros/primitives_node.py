"""primitives_node: executes cloth primitives on the robot's joint states, over the lockstep protocol.

Goals come on the `primitive_goal` topic (qdp_interfaces/PrimitiveGoal) or through the
`execute_primitive` action (feedback, cancel). Each is validated (a GoalError is REJECTED with its reason
and nothing moves); a goal arriving while another runs is REJECTED as busy. A valid goal is ACCEPTED, then
RUNNING: on every `control/joint_state` message the core `PrimitiveRun` gives the next torque, published on
`control/torque_command` stamped with that joint state's stamp (see sim_node for the protocol), or a gripper
command: a goal of franka_gripper's `franka_gripper/grasp` action to close (its result is the grasp's success), of
`franka_gripper/move` to open (`gripper.*` parameters: GripperConfig); the run waits for the result. SUCCEEDED /
FAILED end it, with coverage before/after from `episode` (the sim's), or with `node.coverage_topic` from the
camera's (qdp_interfaces/ClothCoverage, coverage_node's `perception/coverage`). No joint state for
node.state_timeout_s (the sim died), or no gripper result for node.gripper_timeout_s, fails the goal; the node stays
up for the next. A valid goal that comes before the robot's first joint state (a restarted node) starts on that
state, or is REJECTED when none comes within node.state_timeout_s.
Joint states are read by name with `robot.joint_prefix` (panda or fr3): one that lacks an arm joint REJECTS the
next goal, or FAILS the running one, with the reason naming the joint, and no torque answers it.
Statuses go on `primitive_status` (transient local: a late joiner gets the recent history).

External mode (`controller: external`): the robot's own Cartesian controller runs the impedance law (on a real
Franka: franka_ros2's cartesian_impedance_example_controller; in the sim its stand-in in arm_container). The node
reads the robot's joint states by name on `reference.state_topic` and, once per `1 / reference.rate_hz` of their
stamps' time, answers with the next geometry_msgs/PoseStamped target in the base frame (`<prefix>_link0`) on
`reference.topic`, led by the controller's lag (qdp_primitives.core.reference). The run, the gripper actions, the
tracking-error abort (from the joint states by forward kinematics) and the statuses are internal mode's. A stream
that stalls for more than `reference.max_gap_s` of robot time (this node stopped or starved) fails the goal: the
gripper opens and the arm holds where it is.

The goal topic's contract (docs/robustness.md): every goal taken from `primitive_goal` gets exactly one final
status (REJECTED, or ACCEPTED then SUCCEEDED / FAILED). Its reader keeps qos.GOALS' 4096 goals, more than one
publisher can send while the executor is busy, and each goal is answered in its callback (validation takes
microseconds, a valid goal's plan milliseconds). A goal DDS dropped before it was taken (a hole in its writer's
sequence numbers, or a `message_lost` event: ledger.py) is counted and logged; the counters are on `/diagnostics`
(diagnostic_msgs/DiagnosticArray, once a second, status name `primitives_node`).

The impedance gains (LIVE_GAINS) are live parameters (`ros2 param set`) where this node runs the law (internal
mode): a set takes effect at the next goal, whose run gets a controller with the new gains; the other parameters
are read-only.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSMessageLostInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from sensor_msgs.msg import JointState

from franka_msgs.action import Grasp, Move
from franka_msgs.msg import GraspEpsilon
from qdp_common.ros import qos
from qdp_common.ros.convert import MessageError, ns_from_time
from qdp_common.ros.joints import joint_state_arrays, torque_command_msg
from qdp_common.ros.lockstep import LockstepPort, LockstepPublisher
from qdp_common.ros.params import declare_config, declare_live_config, parameters_checked
from qdp_common.ros.runner import run_node
from qdp_common.workspace import Workspace
from qdp_interfaces.action import ExecutePrimitive
from qdp_interfaces.msg import ClothCoverage, EpisodeState, PrimitiveStatus
from qdp_interfaces.msg import PrimitiveGoal as GoalMsg
from qdp_primitives.core.goal_tracker import GoalTracker, WaitingGoal, admission_error
from qdp_primitives.core.impedance import CartesianImpedanceController
from qdp_primitives.core.ledger import GoalLedger
from qdp_primitives.core.load import PrimitivesNodeConfig
from qdp_primitives.core.primitives import GoalError, PrimitiveGoal
from qdp_primitives.core.reference import PoseTarget, ReferenceLaw, base_frame
from qdp_primitives.core.stepper import ExecutionConfig, Gripper, GripperConfig, PrimitiveRun, Request, Torque
from qdp_primitives.ros.convert import FINAL_STATES, goal_from_msg, pose_target_msg, status_msg

S = PrimitiveStatus
GRASP_ACTION, MOVE_ACTION = "franka_gripper/grasp", "franka_gripper/move"
"""franka_gripper's actions (relative names: a remap or namespace moves them to the real gripper node's)."""
LIVE_GAINS = tuple(f"impedance.{name}" for name in (
    "translational_stiffness_n_per_m", "rotational_stiffness_nm_per_rad", "damping_ratio", "nullspace_stiffness"))
"""The gains of qdp's own impedance law that `ros2 param set` changes while the node runs (at the next goal)."""


def _gains_elsewhere(config: PrimitivesNodeConfig) -> str:
    """Why the live gains cannot be set: under `controller: external` the robot's controller runs the law."""
    return ("the robot's own controller runs the impedance law (controller: external): set its gains there"
            if config.controller == "external" else "")


@dataclass(frozen=True)
class Handles:
    """The ROS side of the goal being executed: the future its final status completes and, for a goal sent through
    the action, the action's goal handle."""

    done: Future
    goal_handle: object | None


class PrimitivesNode(Node):
    """Thin wrapper: parameters, topics, action; the motion is qdp_primitives.core.stepper.PrimitiveRun, the goal's
    bookkeeping qdp_primitives.core.goal_tracker.GoalTracker."""

    def __init__(self, **node_kwargs: object) -> None:
        super().__init__("primitives_node", parameter_overrides=[Parameter("use_sim_time", value=True)], **node_kwargs)
        self.live = declare_live_config(self, PrimitivesNodeConfig, LIVE_GAINS, "at the next goal",
                                        refusal=_gains_elsewhere)
        self.config = self.live.value
        self.workspace = declare_config(self, Workspace, "workspace.")
        self.exec = declare_config(self, ExecutionConfig, "node.")
        self.gripper = declare_config(self, GripperConfig, "gripper.")
        parameters_checked(self)
        self.prefix = self.config.robot.joint_prefix
        self.state_error: str | None = None
        self.external = self.config.controller == "external"
        # what every run computes its commands with (each run resets it): the impedance law, or in external mode
        # the pose targets for the robot's own controller
        self.controller: CartesianImpedanceController | ReferenceLaw = (
            ReferenceLaw(self.config.reference, self.config.impedance) if self.external
            else CartesianImpedanceController(self.config.impedance, self.exec.control_period_s))
        self.dt_ns = round(self.exec.control_period_s * 1e9)
        self.active: GoalTracker | None = None
        self.waiting: WaitingGoal | None = None
        self.state: tuple[int, np.ndarray, np.ndarray] | None = None
        self.coverage: tuple[int, float] | None = None
        self.episode: EpisodeState | None = None
        self._ids = itertools.count(1)
        self.ledger = GoalLedger()
        ref = self.config.reference
        self.target_period_ns = round(ref.period_s * 1e9)
        if self.external:
            self.reference_pub = self.create_publisher(PoseStamped, ref.topic, qos.SENSOR)
        else:
            self.torque_pub = self.create_publisher(JointState, "control/torque_command", qos.CONTROL)
        self.status_pub = self.create_publisher(PrimitiveStatus, "primitive_status", qos.STATUS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", qos.EVENTS)
        state = (ref.state_topic, qos.SENSOR) if self.external else ("control/joint_state", qos.CONTROL)
        self.state_sub = self.create_subscription(JointState, state[0], self._on_joint_state, state[1])
        self.goal_sub = self.create_subscription(
            GoalMsg, "primitive_goal", self._on_goal_topic, qos.GOALS,
            event_callbacks=SubscriptionEventCallbacks(message_lost=self._on_goals_lost))
        self.create_subscription(EpisodeState, "episode", self._on_episode, qos.LATCHED)
        if self.exec.coverage_topic:
            self.create_subscription(ClothCoverage, self.exec.coverage_topic, self._on_camera_coverage, qos.EVENTS)
        self.hand = {close: (name, ActionClient(self, action, name))
                     for close, action, name in ((True, Grasp, GRASP_ACTION), (False, Move, MOVE_ACTION))}
        self.action = ActionServer(self, ExecutePrimitive, "execute_primitive", execute_callback=self._execute,
                                   goal_callback=lambda _g: GoalResponse.ACCEPT,
                                   cancel_callback=lambda _g: CancelResponse.ACCEPT)
        self.create_timer(0.05, self._watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(1.0, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def lockstep_port(self) -> LockstepPort:
        """The torque end of the lockstep, for a container that passes it in memory (arm_container)."""
        if self.external:
            raise RuntimeError("controller: external streams pose targets; it has no torque lockstep to pass")
        return LockstepPort(self.torque_pub.topic_name, self.state_sub.topic_name, self._on_joint_state,
                            self._lockstep_go_local, lambda: None)

    def _lockstep_go_local(self, publisher: LockstepPublisher) -> None:
        self.destroy_publisher(self.torque_pub)
        self.destroy_subscription(self.state_sub)
        self.torque_pub = publisher

    # --- goals in -------------------------------------------------------------------------------------------
    def _on_goal_topic(self, msg: GoalMsg, info: dict) -> None:
        seq = info.get("publication_sequence_number")
        if seq is not None:
            gap = self.ledger.gaps.take(int(seq), self.goal_sub.get_publisher_count())
            if gap:
                self._lost(gap, "a hole in the writer's sequence numbers before goal " + repr(msg.goal_id[:80]))
        self._submit(msg, None)

    def _on_goals_lost(self, info: QoSMessageLostInfo) -> None:
        self.ledger.reported_lost = info.total_count
        self._lost(info.total_count_change, "reported by DDS: message_lost")

    def _lost(self, count: int, how: str) -> None:
        self.get_logger().error(f"{count} goal(s) on primitive_goal were dropped by DDS before this node took them "
                                f"({how}); they get no status. {self.ledger.lost} lost in all: send goals no faster "
                                "than their statuses come back", throttle_duration_sec=1.0)

    async def _execute(self, goal_handle) -> ExecutePrimitive.Result:
        done = self._submit(goal_handle.request.goal, goal_handle)
        status = await done
        if status.state == S.SUCCEEDED:
            goal_handle.succeed()
        elif goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return ExecutePrimitive.Result(status=status)

    def _submit(self, msg: GoalMsg, goal_handle: object | None) -> Future:
        """Validate and start a goal (before the robot's first joint state: hold it for that); the future completes
        with its final PrimitiveStatus."""
        goal_id = msg.goal_id or f"manual-{next(self._ids)}"
        self.ledger.received += 1
        handles = Handles(Future(), goal_handle)
        try:
            physics_dt = self.episode.physics_time_step_s if self.episode is not None else None
            error = admission_error(self.active, self.waiting, self.state_error, self.external, physics_dt,
                                    self.exec.control_period_s)
            if error is not None:
                raise GoalError(error)
            goal = goal_from_msg(msg)
        except GoalError as exc:
            self._reject(goal_id, str(exc), handles)
            return handles.done
        if self.state is None:
            self.waiting = WaitingGoal(goal_id, time.monotonic(), goal, handles)
            self.get_logger().info(f"goal {goal_id} waits for the robot's first joint state (up to "
                                   f"{self.exec.state_timeout_s} s)")
        else:
            self._start(goal_id, goal, handles)
        return handles.done

    def _start(self, goal_id: str, goal: PrimitiveGoal, handles: Handles) -> None:
        """Plan the goal from the robot's latest joint state and run it (ACCEPTED), or REJECT it."""
        try:
            self._take_live_gains()
            run = PrimitiveRun(goal, self.config.primitives, self.workspace, self.controller, self.state[1])
        except GoalError as exc:
            self._reject(goal_id, str(exc), handles)
            return
        cov = self.coverage[1] if self.coverage else math.nan
        self.active = GoalTracker(goal_id, run, cov, time.monotonic(), handles)
        self._publish(goal_id, S.ACCEPTED)
        recover = ", first moving home in joint space: a joint is near its limit" if run.recovery else ""
        self.get_logger().info(f"goal {goal_id} ACCEPTED: {goal.primitive} ({run.stats.steps_planned} control steps"
                               f"{recover})")

    def _reject(self, goal_id: str, reason: str, handles: Handles) -> None:
        handles.done.set_result(self._publish(goal_id, S.REJECTED, reason))
        self.get_logger().warning(f"goal {goal_id} REJECTED: {reason}")

    def _take_live_gains(self) -> None:
        """Between goals: the gains set since the last goal go into a new controller (each run resets it anyway)."""
        new = self.live.take()
        if new is not None:
            self.config = new
            self.controller = CartesianImpedanceController(new.impedance, self.exec.control_period_s)

    # --- the control loop ---------------------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        try:
            stamp, q, dq = joint_state_arrays(msg, self.prefix)
        except MessageError as exc:
            self._bad_joint_state(str(exc))
            return
        self.state, self.state_error = (stamp, q, dq), None
        if self.waiting is not None:
            waiting, self.waiting = self.waiting, None
            self._start(waiting.goal_id, waiting.goal, waiting.handle)
        a, now = self.active, time.monotonic()
        if a is None or not a.take_state(now):
            return  # no goal, or waiting for the gripper (the sim is paused on our next command)
        if not a.started:
            a.begin(stamp, now, self.coverage[1] if self.coverage else None)
            self._publish(a.goal_id, S.RUNNING)
            self._handle(a.run.start(q, dq), stamp)
            return
        due = a.stream_due(stamp, self.config.reference) if self.external else a.lockstep_due(stamp)
        if not due:
            return
        if self._cancel_requested(a):
            a.run.abort("cancelled by the action client")
        self._handle(a.run.send_state(q, dq), stamp)

    def _handle(self, request: Request | None, stamp: int) -> None:
        a = self.active
        if request is None:
            a.ended(stamp, time.monotonic())
            self._finish_when_measured()
        elif isinstance(request, (Torque, PoseTarget)):
            if isinstance(request, Torque):
                a.sent_torque(stamp, self.dt_ns)
                self.torque_pub.publish(torque_command_msg(stamp, request.torque_nm, self.prefix))
            else:
                a.sent_target(stamp, self.target_period_ns, self.state[0] if self.state else None)
                self.reference_pub.publish(pose_target_msg(request, stamp, base_frame(self.prefix)))
            if a.progress_due(stamp, self.exec.status_period_s):
                self._publish_progress(a)
        else:
            self._command_gripper(request, stamp)

    def _bad_joint_state(self, error: str) -> None:
        """A joint state without the arm's joints: nothing answers it; the running goal fails, the next is rejected."""
        self.state_error = error
        self.get_logger().error(f"joint state ignored: {error}", throttle_duration_sec=1.0)
        if self.waiting is not None:
            waiting, self.waiting = self.waiting, None
            self._reject(waiting.goal_id, f"the robot's joint state is unusable: {error}", waiting.handle)
        a = self.active
        if a is not None and a.end_ns is None:
            self._end(S.FAILED, f"{a.run.stats.phase}: the robot's joint state is unusable: {error}")

    def _command_gripper(self, request: Gripper, stamp: int) -> None:
        a = self.active
        action, client = self.hand[request.close]
        token = a.gripper_sent(action, time.monotonic())

        def answered(success: bool, error: str) -> None:
            if self.active is not a or not a.gripper_answered(token):
                return  # the goal ended meanwhile (the gripper timed out, the robot went away)
            if not success:
                self.get_logger().warning(f"goal {a.goal_id}: {a.gripper_action}: {error}")
            self._handle(a.run.send_gripper(success), stamp)

        def accepted(f: Future) -> None:
            handle = f.result()
            if handle is None or not handle.accepted:
                answered(False, "the gripper rejected the goal")
                return
            handle.get_result_async().add_done_callback(
                lambda r: answered(bool(r.result().result.success), r.result().result.error))

        client.send_goal_async(self._hand_goal(request.close)).add_done_callback(accepted)

    def _hand_goal(self, close: bool) -> Grasp.Goal | Move.Goal:
        """franka_gripper's grasp goal (close) or move goal to the open width, from the `gripper.*` parameters."""
        g = self.gripper
        if close:
            return Grasp.Goal(width=g.grasp_width_m, speed=g.grasp_speed_mps, force=g.grasp_force_n,
                              epsilon=GraspEpsilon(inner=g.grasp_epsilon_inner_m, outer=g.grasp_epsilon_outer_m))
        return Move.Goal(width=g.open_width_m, speed=g.open_speed_mps)

    def _cancel_requested(self, a: GoalTracker) -> bool:
        return a.handle.goal_handle is not None and a.handle.goal_handle.is_cancel_requested

    # --- ending -----------------------------------------------------------------------------------------
    def _on_episode(self, msg: EpisodeState) -> None:
        self.episode = msg
        if not self.exec.coverage_topic:
            self._measured(ns_from_time(msg.header.stamp), msg.coverage)

    def _on_camera_coverage(self, msg: ClothCoverage) -> None:
        self._measured(ns_from_time(msg.header.stamp), msg.coverage)

    def _measured(self, stamp_ns: int, coverage: float) -> None:
        """A coverage measurement (the sim's, or the camera's with node.coverage_topic) stamped `stamp_ns`."""
        self.coverage = (stamp_ns, coverage)
        a = self.active
        if a is not None:
            a.late_coverage(stamp_ns, coverage)
            self._finish_when_measured()

    def _finish_when_measured(self) -> None:
        a = self.active
        outcome = a.outcome(self.coverage, time.monotonic(), self.exec.coverage_wait_s)
        if outcome is not None:
            self._end(S.FAILED if outcome.failed else S.SUCCEEDED, outcome.reason, outcome.coverage_after)

    def _end(self, state: int, reason: str, coverage_after: float = math.nan) -> None:
        a, self.active = self.active, None
        stats = a.run.stats
        status = self._publish(a.goal_id, state, reason, stats.progress, (a.coverage_before, coverage_after),
                               (stats.tracking_rms_m, stats.tracking_max_m), stats.grasp_success)
        text = a.summary(state == S.SUCCEEDED, reason, coverage_after, self.external)
        if state == S.SUCCEEDED:  # rclpy: one severity per logging call site
            self.get_logger().info(text)
        else:
            self.get_logger().error(text)
        a.handle.done.set_result(status)

    def _watchdog(self) -> None:
        if self.waiting is not None and (expired := self.waiting.expired(time.monotonic(), self.exec)) is not None:
            waiting, self.waiting = self.waiting, None
            self._reject(waiting.goal_id, expired, waiting.handle)
        a = self.active
        if a is None:
            return
        if a.end_ns is not None:
            self._finish_when_measured()
            return
        overdue = a.overdue(time.monotonic(), self.exec)
        if overdue is not None:
            self._end(S.FAILED, overdue)

    # --- statuses ------------------------------------------------------------------------------------------
    def _publish(self, goal_id: str, state: int, reason: str = "", progress: float = 0.0,
                 coverage: tuple[float, float] = (math.nan, math.nan), tracking: tuple[float, float] = (0.0, 0.0),
                 grasp: bool = False) -> PrimitiveStatus:
        stamp = self.state[0] if self.state else 0
        if state in FINAL_STATES and self.state is None:
            stamp = self.get_clock().now().nanoseconds
        msg = status_msg(goal_id, state, stamp, reason, progress, coverage, tracking, grasp)
        self.status_pub.publish(msg)
        book = self.ledger
        book.answered += state in FINAL_STATES
        book.accepted += state == S.ACCEPTED
        book.rejected += state == S.REJECTED
        book.busy += state == S.REJECTED and reason.startswith("busy")
        return msg

    def _publish_diagnostics(self) -> None:
        book = self.ledger
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK if book.lost == 0 else DiagnosticStatus.WARN, name=self.get_name(),
            message="every goal taken is answered" if book.lost == 0 else f"{book.lost} goals lost by DDS, unanswered",
            hardware_id="qdp_primitives", values=[KeyValue(key=k, value=str(v)) for k, v in book.as_dict().items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_pub.publish(array)

    def _publish_progress(self, a: GoalTracker) -> None:
        stats = a.run.stats
        self._publish(a.goal_id, S.RUNNING, "", stats.progress, (a.coverage_before, math.nan),
                      (stats.tracking_rms_m, stats.tracking_max_m), stats.grasp_success)
        if a.handle.goal_handle is not None:
            a.handle.goal_handle.publish_feedback(ExecutePrimitive.Feedback(progress=stats.progress, phase=stats.phase))


def main(argv: list[str] | None = None) -> int:
    """Entry point of `primitives_node` (`ros2 run qdp_primitives primitives_node`)."""
    return run_node(PrimitivesNode, argv, prog="primitives_node")


if __name__ == "__main__":
    raise SystemExit(main())
