"""policy_node: decides the next primitive with the SDQN and sends it to primitives_node.

Loop: wait for an idle robot (no goal of this episode in flight) and a fresh image (qdp_perception.ros.camera_intake:
colour and depth whose own stamps are the nearest within `image_pair_tolerance_s`, taken after the last goal ended,
undistorted with `rgb/camera_info`'s K and D, since the policy was trained on pinhole images, and placed by the
calibration file's T_base_camera, config/camera_calibration.yaml), decide (`PolicyRunner.decide`, 0.2-1 s of CPU:
the node's only thread waits for it, there is nothing else to do meanwhile), publish the goal on `primitive_goal`, the
Q-maps on `policy/q_pick` / `policy/q_place` (32FC1 in the policy's view, masked pixels NaN) and the pick
and place on `policy/decision` (PoseArray in the world); then wait for the goal's final status. The arm's
pixels are shown as bare table before deciding (`self_filter`, from the newest `joint_states`: the policy
was trained on images without the arm; qdp_perception.core.self_filter). The episode
ends after `max_interactions` goals, at `target_coverage`, or, with `stop_on_value`, when the decided move's Q3
is below `stop_q_threshold` (no move is expected to help; the move is not sent): qdp_policy.core.stop.StopRule,
the evaluator's rule, applied by qdp_policy.core.episode_tracker. The coverage is the camera's, measured on the first
image after each goal (the policy's view with the arm shown as bare table, over `cloth_flat_area_m2`:
qdp_perception.core.camera_coverage, as coverage_node measures it for the statuses); the sim's ground truth
(`episode`) is only logged beside it.
The end is logged with its reason and published once on `policy/episode_end` (PolicyEpisodeEnd, transient local); with
`exit_when_done` the node exits 0. The episode ends once an image taken after the last goal has been measured (so a
recording holds the final state).
A restarted node resumes the episode from the status history (see qdp_policy.core.deploy).
`max_interactions`, `target_coverage` and `stop_q_threshold` are live parameters (`ros2 param set`): a set takes
effect between goals, before the next decision; the other parameters are read-only.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from geometry_msgs.msg import Pose, PoseArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image

from qdp_common.ros import qos
from qdp_common.ros.convert import ns_from_time, time_from_ns
from qdp_common.ros.params import declare_live_config, parameters_checked, reject_unknown_parameters
from qdp_common.ros.runner import run_node
from qdp_interfaces.msg import EpisodeState, PolicyEpisodeEnd, PrimitiveGoal, PrimitiveStatus
from qdp_perception.core.camera_coverage import cloth_flat_area_m2, observation_coverage
from qdp_perception.core.intake import base_camera_pose
from qdp_perception.ros.camera_intake import CameraIntake, Images
from qdp_perception.ros.convert import float_image_msg
from qdp_policy.core.deploy import PolicyNodeConfig
from qdp_policy.core.deployment import load_runner, rule_summary
from qdp_policy.core.episode_tracker import EpisodeTracker
from qdp_policy.core.stop import NO_GAIN_EXPECTED
from qdp_primitives.ros.convert import STATE_NAMES, goal_msg, point_msg

END_LINGER_S = 0.5
"""Wall time between publishing the episode's end and exiting [s]."""
LIVE = ("max_interactions", "target_coverage", "stop_q_threshold")
"""The stop rule's parameters that `ros2 param set` changes while the node runs (between goals)."""


class PolicyNode(Node):
    """Thin wrapper around qdp_policy.core.inference.PolicyRunner and qdp_policy.core.episode_tracker.EpisodeTracker."""

    def __init__(self) -> None:
        super().__init__("policy_node", parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.live = declare_live_config(self, PolicyNodeConfig, LIVE, "between goals, before the next decision")
        self.cfg = self.live.value
        reject_unknown_parameters(self)
        T_base_camera = base_camera_pose(self.cfg.camera_calibration)
        self.rule = self.cfg.stop_rule()
        self.runner = load_runner(self.cfg)
        self.get_logger().info(f"loaded {self.cfg.checkpoint_path()} ({self.runner.spec.primitive}); "
                               f"{rule_summary(self.rule)}")
        parameters_checked(self)  # the calibration and the checkpoint named load: QDP_CHECK_ONLY stops here
        self.exit_code = 0
        self.tracker: EpisodeTracker | None = None
        self.episode: EpisodeState | None = None
        self._area_problem = ""
        self.history_since: float | None = None
        self.decisions: list[float] = []
        self._resumed_logged = False
        self.goal_pub = self.create_publisher(PrimitiveGoal, "primitive_goal", qos.GOALS)
        self.q_pick_pub = self.create_publisher(Image, "policy/q_pick", qos.EVENTS)
        self.q_place_pub = self.create_publisher(Image, "policy/q_place", qos.EVENTS)
        self.decision_pub = self.create_publisher(PoseArray, "policy/decision", qos.EVENTS)
        self.end_pub = self.create_publisher(PolicyEpisodeEnd, "policy/episode_end", qos.LATCHED)
        self.camera = CameraIntake(self, T_base_camera, self.cfg.image_pair_tolerance_s, self.cfg.robot.joint_prefix,
                                   self.cfg.self_filter, self._on_image, "no decision")
        self.create_subscription(EpisodeState, "episode", self._on_episode, qos.LATCHED)
        self.status_sub = self.create_subscription(PrimitiveStatus, "primitive_status", self._on_status, qos.EVENTS)
        self._pending_statuses: list[PrimitiveStatus] = []

    # --- inputs ---------------------------------------------------------------------------------------
    def _on_episode(self, msg: EpisodeState) -> None:
        self.episode = msg
        if self.tracker is None or self.tracker.episode_id != msg.episode_id:
            self._start_episode(msg)
        self._maybe_stop()

    def _start_episode(self, msg: EpisodeState) -> None:
        try:
            area = cloth_flat_area_m2(self.cfg.cloth_flat_area_m2, msg.cloth_width_m, msg.cloth_length_m)
        except ValueError as exc:
            if self._area_problem != msg.episode_id:  # once per episode: nothing is decided without it
                self._area_problem = msg.episode_id
                self.get_logger().error(f"episode {msg.episode_id} not started: {exc}")
            return
        self.tracker = EpisodeTracker(msg.episode_id, area)
        for status in self._pending_statuses:
            self._on_status(status)
        self._pending_statuses.clear()
        self.get_logger().info(f"episode {msg.episode_id}: the sim's coverage {msg.coverage:.3f}; the camera's is "
                               f"measured over a flat cloth of {area:.4f} m^2")

    def _on_status(self, msg: PrimitiveStatus) -> None:
        if self.history_since is None:
            self.history_since = time.monotonic()
        if self.tracker is None:
            self._pending_statuses.append(msg)
            return
        if self.tracker.on_status(msg.goal_id, msg.state, ns_from_time(msg.header.stamp)):
            self.get_logger().info(
                f"step {self.tracker.progress.done}: {msg.goal_id} {STATE_NAMES[msg.state]}, the status's coverage "
                f"{msg.coverage_before:.3f} -> {msg.coverage_after:.3f}{' (' + msg.reason + ')' if msg.reason else ''}")
            self._maybe_stop()

    def _on_image(self) -> None:
        self._maybe_decide()
        self._maybe_stop()

    # --- deciding -------------------------------------------------------------------------------------------
    def _primitives_up(self) -> bool:
        return self.status_sub.get_publisher_count() > 0 and self.goal_pub.get_subscription_count() > 0

    def _idle(self) -> bool:
        """An episode is on, no goal of it in flight, the lens known, the status history waited for."""
        t = self.tracker
        if t is None or self.camera.info is None or t.progress.in_flight:
            return False
        if self.history_since is None:
            if not self._primitives_up():
                return False  # primitives_node is not up: its history would be lost
            self.history_since = time.monotonic()
        return time.monotonic() - self.history_since >= self.cfg.history_wait_s

    def _ready(self) -> bool:
        """Idle, the episode goes on and primitives_node is up to take the goal."""
        if not self._idle() or self._end_reason() is not None or not self._primitives_up():
            return False
        p = self.tracker.progress
        if not self._resumed_logged:
            self._resumed_logged = True
            self.get_logger().info(f"episode {p.episode_id}: resuming after {p.done} interactions, next goal "
                                   f"{p.next_goal_id()}" if p.done else f"episode {p.episode_id}: first decision")
        return True

    def _maybe_decide(self) -> None:
        """On the newest image after the last goal, with the robot idle: measure the state's coverage (once per
        state), end the episode or decide the next goal."""
        pair = self.camera.newest_pair()
        if pair is None or not self._idle():
            return
        rgb, depth, stamp = pair
        t = self.tracker
        if stamp <= t.progress.last_final_ns or (not t.wants_image and not self._ready()):
            return  # an image of the state before the last goal, or nothing to measure nor decide
        seen = self.camera.seen(rgb, depth, stamp)
        if seen is None:
            return  # nothing is measured or decided without the arm's posture or on an unreadable image
        images, arm_q = seen
        if t.wants_image:
            self._measure(images, arm_q, stamp)
            self._maybe_stop()
        if self._ready():
            self._decide(images, arm_q, stamp)

    def _measure(self, images: Images, arm_q: np.ndarray | None, stamp: int) -> None:
        """The camera's coverage of the state after the last goal (the policy's view, the arm as bare table)."""
        t = self.tracker
        t.observe(observation_coverage(self.runner.observe(*images, arm_q), t.flat_area_m2), stamp)
        sim = (f" (the sim's {self.episode.coverage:.3f})"
               if self.episode is not None and self.episode.episode_id == t.episode_id else "")
        self.get_logger().info(f"episode {t.episode_id} after {t.progress.done} interactions: the camera's coverage "
                               f"{t.coverage:.3f}{sim} on the image of t = {stamp / 1e9:.2f} s")

    def _decide(self, images: Images, arm_q: np.ndarray | None, stamp: int) -> None:
        t0 = time.perf_counter()
        decision = self.runner.decide(*images, arm_q)
        self.decisions.append(time.perf_counter() - t0)
        q_greedy = (float(decision.q_theta[decision.theta_index]) if decision.q_theta is not None else math.nan)
        if self.tracker.stop_before_moving(self.rule, q_greedy) is not None:
            why = self.rule.describe(NO_GAIN_EXPECTED, q_greedy)
            self.get_logger().info(f"{self.tracker.progress.next_goal_id()} not sent: {why}")
            self._maybe_stop()
            return
        goal_id = self.tracker.start_goal()
        now = self.get_clock().now().nanoseconds
        self.goal_pub.publish(goal_msg(decision.goal(), goal_id, now, stamp, decision.pick_uv, decision.place_uv))
        self._publish_views(decision, stamp)
        unfiltered = ("" if arm_q is not None else
                      f" (arm not filtered out: {'off' if not self.cfg.self_filter else 'no joint_states'})")
        self.get_logger().info(
            f"{goal_id}: {decision.primitive} pick {np.round(decision.pick_m, 3).tolist()} -> place "
            f"{np.round(decision.place_m, 3).tolist()} (h {decision.lift_height_m}, t {decision.duration_s}, "
            f"v {decision.mid_speed_mps}; Q3 {q_greedy:.3f}); decided in {self.decisions[-1]:.2f} s on the image of "
            f"t = {stamp / 1e9:.2f} s{unfiltered}")

    def _publish_views(self, decision, stamp: int) -> None:
        for pub, q in ((self.q_pick_pub, decision.q_pick), (self.q_place_pub, decision.q_place)):
            view = np.where(np.asarray(q) <= -1e8, np.nan, q).astype(np.float32)
            pub.publish(float_image_msg(view, stamp, "policy_view"))
        poses = PoseArray(poses=[Pose(position=point_msg(decision.pick_m)), Pose(position=point_msg(decision.place_m))])
        poses.header.stamp = time_from_ns(stamp)
        poses.header.frame_id = "world"
        self.decision_pub.publish(poses)

    # --- ending -----------------------------------------------------------------------------------------------
    def _take_live(self) -> None:
        """Between goals, the live parameters' safe point: a stop rule set since the last call goes into force."""
        if not self.tracker.progress.in_flight and (new := self.live.take()) is not None:
            self.cfg, self.rule = new, new.stop_rule()

    def _end_reason(self) -> str | None:
        """Why the episode is over (qdp_policy.core.episode_tracker), or None while it goes on."""
        if self.tracker is None:
            return None
        self._take_live()
        return self.tracker.end_reason(self.rule)

    def _maybe_stop(self) -> None:
        if self.tracker is None:
            return
        self._take_live()
        if (end := self.tracker.end(self.rule)) is None:
            return  # goes on, or its final state is not measured yet (for the record: the run's last picture)
        msg = PolicyEpisodeEnd(**dataclasses.asdict(end))
        msg.header.stamp = self.get_clock().now().to_msg()
        self.end_pub.publish(msg)
        sim = (f" (the sim's {self.episode.initial_coverage:.3f} -> {self.episode.coverage:.3f})"
               if self.episode is not None and self.episode.episode_id == end.episode_id else "")
        self.get_logger().info(f"episode {end.episode_id} done after {end.interactions} interactions: {end.detail}; "
                               f"coverage {end.coverage_start:.3f} -> {end.coverage_final:.3f}{sim}")
        if self.cfg.exit_when_done:  # after a moment of wall time: the reliable end message reaches the recorder
            self._exit_timer = self.create_timer(END_LINGER_S, self.context.try_shutdown,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))


def main(argv: list[str] | None = None) -> int:
    """Entry point of `policy_node` (`ros2 run qdp_policy policy_node`)."""
    return run_node(PolicyNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
