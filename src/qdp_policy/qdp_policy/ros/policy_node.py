"""policy_node: decides the next primitive with the SDQN and sends it to primitives_node.

Loop: wait for an idle robot (no goal of this episode in flight) and a fresh image (colour and depth whose own
stamps are the nearest within `image_pair_tolerance_s`, taken after the last goal ended), undistort both with
`rgb/camera_info`'s K and D (the policy was trained on pinhole images), place the camera by the calibration file's
T_base_camera (config/camera_calibration.yaml), decide (`PolicyRunner.decide`, 0.2-1 s of CPU: the node's
only thread waits for it, there is nothing else to do meanwhile), publish the goal on `primitive_goal`, the
Q-maps on `policy/q_pick` / `policy/q_place` (32FC1 in the policy's view, masked pixels NaN) and the pick
and place on `policy/decision` (PoseArray in the world); then wait for the goal's final status. The arm's
pixels are shown as bare table before deciding (`self_filter`, from the newest `joint_states`: the policy
was trained on images without the arm; qdp_perception.core.self_filter). The episode
ends after `max_interactions` goals, at `target_coverage`, or, with `stop_on_value`, when the decided move's Q3
is below `stop_q_threshold` (no move is expected to help; the move is not sent): qdp_policy.core.stop.StopRule,
the evaluator's rule. The end is logged with its reason and published once on `policy/episode_end`
(PolicyEpisodeEnd, transient local); with `exit_when_done` the node exits 0.
The episode ends once an image taken after the last goal has arrived (so a recording holds the final state).
A restarted node resumes the episode from the status history (see qdp_policy.core.deploy).
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np
from geometry_msgs.msg import Pose, PoseArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, JointState

from qdp_common import cli
from qdp_common.core.camera import Camera, load_camera_calibration
from qdp_common.ros import qos
from qdp_common.ros.convert import MessageError, ns_from_time, time_from_ns
from qdp_common.ros.joints import joint_positions
from qdp_common.ros.params import declare_config, parameters_checked, reject_unknown_parameters
from qdp_common.ros.runner import run_node
from qdp_interfaces.msg import EpisodeState, PolicyEpisodeEnd, PrimitiveGoal, PrimitiveStatus
from qdp_perception.ros.convert import ImageError, depth_array, float_image_msg, lens_from_info, rgb_array
from qdp_policy.core.deploy import EpisodeProgress, PolicyNodeConfig, nearest_pair
from qdp_policy.core.stop import NO_GAIN_EXPECTED
from qdp_primitives.ros.convert import STATE_NAMES, goal_msg, point_msg

END_LINGER_S = 0.5
"""Wall time between publishing the episode's end and exiting [s]."""
IMAGES_KEPT = 4
"""Colour and depth images kept for pairing, each (the newest)."""


class PolicyNode(Node):
    """Thin wrapper around qdp_policy.core.inference.PolicyRunner."""

    def __init__(self) -> None:
        super().__init__("policy_node", parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.cfg = declare_config(self, PolicyNodeConfig)
        reject_unknown_parameters(self)
        with cli.refused_as("camera_calibration", self.cfg.camera_calibration or "config/camera_calibration.yaml",
                            "a camera calibration file (config/camera_calibration.yaml's form)"):
            self.T_base_camera = load_camera_calibration(self.cfg.camera_calibration or None).T_base_camera.matrix()
        self.rule = self.cfg.stop_rule()
        self.runner = self._load()
        parameters_checked(self)  # the calibration and the checkpoint named load: QDP_CHECK_ONLY stops here
        self.exit_code = 0
        self.progress: EpisodeProgress | None = None
        self.episode: EpisodeState | None = None
        self.colour: deque[Image] = deque(maxlen=IMAGES_KEPT)
        self.depth: deque[Image] = deque(maxlen=IMAGES_KEPT)
        self.info: CameraInfo | None = None
        self.lens = None  # LensDistortion of `info`, made again when it changes
        self._image_problem = ""
        self.coverage_after: float = math.nan
        self.history_since: float | None = None
        self.decisions: list[float] = []
        self.value_stop_q: float | None = None
        """The Q3 of the decided move that the value rule did not send (the episode ends on it)."""
        self._announced = False
        self._resumed_logged = False
        self.goal_pub = self.create_publisher(PrimitiveGoal, "primitive_goal", qos.GOALS)
        self.q_pick_pub = self.create_publisher(Image, "policy/q_pick", qos.EVENTS)
        self.q_place_pub = self.create_publisher(Image, "policy/q_place", qos.EVENTS)
        self.decision_pub = self.create_publisher(PoseArray, "policy/decision", qos.EVENTS)
        self.end_pub = self.create_publisher(PolicyEpisodeEnd, "policy/episode_end", qos.LATCHED)
        self.create_subscription(Image, "rgb/image_raw", lambda m: self._on_image(self.colour, m), qos.SENSOR)
        self.create_subscription(Image, "depth_to_rgb/image_raw", lambda m: self._on_image(self.depth, m), qos.SENSOR)
        self.create_subscription(CameraInfo, "rgb/camera_info", self._on_info, qos.SENSOR)
        self.create_subscription(EpisodeState, "episode", self._on_episode, qos.LATCHED)
        self.status_sub = self.create_subscription(PrimitiveStatus, "primitive_status", self._on_status, qos.EVENTS)
        self.q_arm: np.ndarray | None = None
        self.joints_sub = self.create_subscription(JointState, "joint_states", self._on_joints,
                                                   QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self._pending_statuses: list[PrimitiveStatus] = []

    def _load(self):  # -> PolicyRunner
        # deferred: torch and pinocchio load with the checkpoint, after the node's parameters are checked
        from qdp_policy.core.inference import CheckpointError, PolicyRunner
        from qdp_primitives.core.load import load_primitives_config

        path = self.cfg.checkpoint_path()
        allowed = "a policy checkpoint qdp_train wrote"
        if not path.is_file():
            raise cli.UsageError("checkpoint", str(path), allowed,
                                 "it does not exist: train one (`qdp_train --run-dir runs/NAME`, then copy "
                                 "runs/NAME/checkpoint.pt there) or pass `-p checkpoint:=PATH`")
        with cli.refused_as("checkpoint", str(path), allowed, (CheckpointError,)):
            runner = PolicyRunner.from_checkpoint(path, self.cfg.device or None, min_move_m=self.cfg.min_move_m,
                                                  place_margin_m=self.cfg.place_margin_m)
        runner.check_with(load_primitives_config().primitives)  # the primitives' rules: config/primitives.yaml
        if self.rule.q_threshold is not None:
            from qdp_policy.core.stop import checkpoint_value_stop_problem

            problem = checkpoint_value_stop_problem(path)
            if problem:
                raise cli.UsageError("stop_on_value", "true", "false for this checkpoint (`-p stop_on_value:=false`)",
                                     problem)
        self.get_logger().info(f"loaded {path} ({runner.spec.primitive}); the episode ends after "
                               f"{self.rule.max_interactions} interactions, at coverage {self.rule.target_coverage:g}"
                               + (f" or before a move whose Q3 < {self.rule.q_threshold:g}"
                                  if self.rule.q_threshold is not None else ""))
        return runner

    # --- inputs ---------------------------------------------------------------------------------------
    def _on_info(self, msg: CameraInfo) -> None:
        self.info = msg

    def _on_episode(self, msg: EpisodeState) -> None:
        self.episode = msg
        if self.progress is None or self.progress.episode_id != msg.episode_id:
            self.progress = EpisodeProgress(msg.episode_id)
            self.coverage_after = math.nan
            self.value_stop_q = None
            for status in self._pending_statuses:
                self._on_status(status)
            self.get_logger().info(f"episode {msg.episode_id}: coverage {msg.coverage:.3f}")
        self._maybe_stop()

    def _on_status(self, msg: PrimitiveStatus) -> None:
        if self.history_since is None:
            self.history_since = time.monotonic()
        if self.progress is None:
            self._pending_statuses.append(msg)
            return
        if self.progress.on_status(msg.goal_id, msg.state, ns_from_time(msg.header.stamp)):
            self.coverage_after = msg.coverage_after
            self.get_logger().info(
                f"step {self.progress.done}: {msg.goal_id} {STATE_NAMES[msg.state]}, coverage "
                f"{msg.coverage_before:.3f} -> {msg.coverage_after:.3f}{' (' + msg.reason + ')' if msg.reason else ''}")
            self._maybe_stop()

    def _on_joints(self, msg: JointState) -> None:
        try:
            self.q_arm = joint_positions(msg, self.cfg.robot.joint_prefix)
        except MessageError as exc:
            self.get_logger().error(f"joint state ignored: {exc}", throttle_duration_sec=1.0)

    def _on_image(self, kept: deque[Image], msg: Image) -> None:
        kept.append(msg)
        self._maybe_decide()
        self._maybe_stop()

    # --- deciding -------------------------------------------------------------------------------------------
    def _ready(self) -> bool:
        p = self.progress
        if p is None or self.info is None or p.in_flight or self._finished():
            return False
        if self.status_sub.get_publisher_count() == 0 or self.goal_pub.get_subscription_count() == 0:
            return False  # primitives_node is not up: its history and its answer would be lost
        self.history_since = self.history_since or time.monotonic()
        if time.monotonic() - self.history_since < self.cfg.history_wait_s:
            return False
        if not self._resumed_logged:
            self._resumed_logged = True
            self.get_logger().info(f"episode {p.episode_id}: resuming after {p.done} interactions, next goal "
                                   f"{p.next_goal_id()}" if p.done else f"episode {p.episode_id}: first decision")
        return True

    def _maybe_decide(self) -> None:
        pair = self._image_pair()
        if not self._ready() or pair is None:
            return
        rgb, depth = self.colour[pair[0]], self.depth[pair[1]]
        stamp = ns_from_time(rgb.header.stamp)
        if stamp <= self.progress.last_final_ns:
            return
        arm_q = None
        if self.cfg.self_filter:
            if self.q_arm is None and self.joints_sub.get_publisher_count() > 0:
                return  # the arm's posture is on its way: without it the arm would be taken for cloth
            arm_q = self.q_arm
        images = self._pinhole_images(rgb, depth)
        if images is None:
            return  # nothing is decided on an image that cannot be read (the error is logged)
        t0 = time.perf_counter()
        decision = self.runner.decide(*images, arm_q)
        self.decisions.append(time.perf_counter() - t0)
        q_greedy = (float(decision.q_theta[decision.theta_index]) if decision.q_theta is not None else math.nan)
        if self.rule.before_moving(q_greedy) is not None:
            self.value_stop_q = q_greedy
            why = self.rule.describe(NO_GAIN_EXPECTED, q_greedy)
            self.get_logger().info(f"{self.progress.next_goal_id()} not sent: {why}")
            self._maybe_stop()
            return
        goal_id = self.progress.next_goal_id()
        self.progress.in_flight = goal_id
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

    def _image_pair(self) -> tuple[int, int] | None:
        """Indices of the newest colour image and its depth (nearest stamps within the tolerance), or None."""
        colour_ns = [ns_from_time(m.header.stamp) for m in self.colour]
        depth_ns = [ns_from_time(m.header.stamp) for m in self.depth]
        tolerance_ns = round(self.cfg.image_pair_tolerance_s * 1e9)
        pair = nearest_pair(colour_ns, depth_ns, tolerance_ns)
        if pair is None and len(colour_ns) == len(depth_ns) == IMAGES_KEPT:
            gap_ms = min(abs(c - d) for c in colour_ns for d in depth_ns) / 1e6
            self.get_logger().warning(
                f"no colour image has a depth within image_pair_tolerance_s = {self.cfg.image_pair_tolerance_s} s "
                f"(the nearest are {gap_ms:.1f} ms apart): raise it if the camera stamps its streams further apart",
                throttle_duration_sec=5.0)
        return pair

    def _pinhole_images(self, rgb: Image, depth: Image) -> tuple[np.ndarray, np.ndarray, Camera] | None:
        """RGB, depth [m] (NaN = no reading) and camera of the undistorted image pair; None after logging why it
        cannot be read (once per distinct problem)."""
        try:
            lens = lens_from_info(self.info)
            if lens != self.lens:
                self.lens = lens  # its maps are made at its first use, once
            rgb_img, depth_img = rgb_array(rgb), depth_array(depth)
            images = (self.lens.undistort(rgb_img), self.lens.undistort(depth_img, nearest=True))
        except (ImageError, ValueError) as exc:
            if str(exc) != self._image_problem:
                self._image_problem = str(exc)
                self.get_logger().error(f"no decision on the image of t = {ns_from_time(rgb.header.stamp) / 1e9:.2f}"
                                        f" s: {exc}")
            return None
        self._image_problem = ""
        return (*images, Camera(self.lens.intrinsics, self.T_base_camera))

    def _publish_views(self, decision, stamp: int) -> None:
        for pub, q in ((self.q_pick_pub, decision.q_pick), (self.q_place_pub, decision.q_place)):
            view = np.where(np.asarray(q) <= -1e8, np.nan, q).astype(np.float32)
            pub.publish(float_image_msg(view, stamp, "policy_view"))
        poses = PoseArray(poses=[Pose(position=point_msg(decision.pick_m)), Pose(position=point_msg(decision.place_m))])
        poses.header.stamp = time_from_ns(stamp)
        poses.header.frame_id = "world"
        self.decision_pub.publish(poses)

    # --- ending -----------------------------------------------------------------------------------------------
    def _coverage_now(self) -> float:
        p = self.progress
        return (self.coverage_after if not math.isnan(self.coverage_after)
                else (self.episode.coverage if p.done and self.episode is not None else 0.0))

    def _end_reason(self) -> str | None:
        """Why the episode is over (qdp_policy.core.stop), or None while it goes on."""
        p = self.progress
        if p is None:
            return None
        if self.value_stop_q is not None:
            return NO_GAIN_EXPECTED
        return self.rule.before_deciding(p.done, self._coverage_now())

    def _finished(self) -> bool:
        return self._end_reason() is not None

    def _maybe_stop(self) -> None:
        reason = self._end_reason()
        if self._announced or reason is None or self.progress.in_flight:
            return
        p = self.progress
        rgb = self.colour[-1] if self.colour else None
        if rgb is None or ns_from_time(rgb.header.stamp) <= p.last_final_ns:
            return  # the end is after an image of the final state (for the record: the run's last picture)
        self._announced = True
        q = self.value_stop_q if self.value_stop_q is not None else math.nan
        final = self._coverage_now() if p.done else (self.episode.coverage if self.episode else math.nan)
        start = self.episode.initial_coverage if self.episode is not None else math.nan
        detail = self.rule.describe(reason, q, final)
        end = PolicyEpisodeEnd(episode_id=p.episode_id, reason=reason, detail=detail, interactions=p.done,
                               coverage_start=start, coverage_final=final, q_greedy=q,
                               q_threshold=math.nan if self.rule.q_threshold is None else self.rule.q_threshold)
        end.header.stamp = self.get_clock().now().to_msg()
        self.end_pub.publish(end)
        self.get_logger().info(f"episode {p.episode_id} done after {p.done} interactions: {detail}; coverage "
                               f"{start:.3f} -> {final:.3f}")
        if self.cfg.exit_when_done:  # after a moment of wall time: the reliable end message reaches the recorder
            self._exit_timer = self.create_timer(END_LINGER_S, self.context.try_shutdown,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))


def main(argv: list[str] | None = None) -> int:
    """Entry point of `policy_node` (`ros2 run qdp_policy policy_node`)."""
    return run_node(PolicyNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
