"""coverage_node: the cloth's coverage from the camera, as a real cell measures it (it has no cloth ground truth).

On the newest image pair (qdp_perception.ros.camera_intake: paired by stamp, undistorted, placed by the calibration),
at most once per `period_s` of the images' time and also while the arm moves: the cloth's view at `view_side_px`
with the arm shown as bare table (from `joint_states`, the kinematic self-filter), its cloth pixels' table area over
the flat cloth's area C_max (qdp_perception.core.camera_coverage, as policy_node measures a state). Each measurement
is published on `perception/coverage` (qdp_interfaces/ClothCoverage, stamped with the image's stamp), which
primitives_node's statuses take their coverage from on a real cell (`node.coverage_topic:=perception/coverage`).
C_max is `cloth_flat_area_m2`, or with 0 the `episode` topic's cloth size (the sim's; a real cell sets the
parameter). While the arm moves between its joint state and the image, a value can be off by the arm's motion; the
arm at rest after a goal cannot. `period_s` is live (`ros2 param set`: in force at the next measurement); the other
parameters are read-only.
Parameters: config/coverage.yaml (CoverageNodeConfig).
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.parameter import Parameter

from qdp_common.ros import qos
from qdp_common.ros.convert import time_from_ns
from qdp_common.ros.params import declare_live_config, parameters_checked, reject_unknown_parameters
from qdp_common.ros.runner import run_node
from qdp_common.workspace import Workspace
from qdp_interfaces.msg import ClothCoverage, EpisodeState
from qdp_perception.core.camera_coverage import CoverageNodeConfig, cloth_flat_area_m2, observation_coverage
from qdp_perception.core.cloth_view import ClothViewer
from qdp_perception.core.intake import base_camera_pose
from qdp_perception.ros.camera_intake import CameraIntake

LIVE = ("period_s",)
"""The parameters `ros2 param set` changes while the node runs."""


class CoverageNode(Node):
    """Thin wrapper around qdp_perception.core.camera_coverage on the camera's image pairs."""

    def __init__(self) -> None:
        super().__init__("coverage_node", parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.live = declare_live_config(self, CoverageNodeConfig, LIVE, "at the next measurement")
        self.cfg = self.live.value
        reject_unknown_parameters(self)
        T_base_camera = base_camera_pose(self.cfg.camera_calibration)
        parameters_checked(self)  # the calibration named loads: QDP_CHECK_ONLY stops here
        self.viewer = ClothViewer(self.cfg.view_side_px, Workspace())
        self.flat_area_m2 = self.cfg.cloth_flat_area_m2 or None
        self._area_problem = ""
        self._last_ns = -1  # stamp of the last pair measured [ns]
        self.pub = self.create_publisher(ClothCoverage, "perception/coverage", qos.EVENTS)
        if not self.cfg.cloth_flat_area_m2:
            self.create_subscription(EpisodeState, "episode", self._on_episode, qos.LATCHED)
        self.camera = CameraIntake(self, T_base_camera, self.cfg.image_pair_tolerance_s, self.cfg.robot.joint_prefix,
                                   self.cfg.self_filter, self._on_image, "no coverage measured")

    def _on_episode(self, msg: EpisodeState) -> None:
        try:
            self.flat_area_m2 = cloth_flat_area_m2(0.0, msg.cloth_width_m, msg.cloth_length_m)
        except ValueError as exc:
            self.flat_area_m2 = None
            if self._area_problem != msg.episode_id:  # once per episode
                self._area_problem = msg.episode_id
                self.get_logger().error(f"episode {msg.episode_id}: no coverage measured: {exc}")

    def _on_image(self) -> None:
        if (new := self.live.take()) is not None:
            self.cfg = new
        pair = self.camera.newest_pair()
        if pair is None or self.flat_area_m2 is None:
            return
        rgb, depth, stamp = pair
        if stamp <= self._last_ns or (self._last_ns >= 0 and stamp < self._last_ns + round(self.cfg.period_s * 1e9)):
            return  # measured already, or within the period of the last measurement
        if (seen := self.camera.seen(rgb, depth, stamp)) is None:
            return
        images, arm_q = seen
        self._last_ns = stamp
        area = self.flat_area_m2
        coverage = observation_coverage(self.viewer.observe(*images, arm_q), area)
        msg = ClothCoverage(coverage=coverage, covered_area_m2=coverage * area, flat_area_m2=area)
        msg.header.stamp, msg.header.frame_id = time_from_ns(stamp), rgb.header.frame_id
        self.pub.publish(msg)


def main(argv: list[str] | None = None) -> int:
    """Entry point of `coverage_node` (`ros2 run qdp_perception coverage_node`)."""
    return run_node(CoverageNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
