"""camera_node: the simulated Azure Kinect, with the ROS driver's topic names and encodings.

Design: the node renders a copy of the scene in its own PyBullet world (`SceneMirror`), from the cloth
state the sim publishes (`cloth/points`, an organised point cloud of the mesh vertices) and the arm's
`joint_states`. Rendering a 1280 x 720 frame costs 0.2-0.3 s of CPU; in its own process it runs beside the
physics instead of stalling the lockstep control loop. Every `1 / rate_hz` of sim time it renders the
newest cloth state through the calibration's lens (a pinhole render, larger by any margin the lens sees beyond
it, remapped by its `rational_polynomial` distortion: LensDistortion) and publishes
  rgb/image_raw (bgra8) and rgb/camera_info with the cloth state's stamp,
  depth_to_rgb/image_raw (16UC1 [mm] or 32FC1 [m], 0 = no reading) and depth_to_rgb/camera_info
  `depth_stamp_offset_s` later (the depth is registered to the colour camera, as the driver's depth_to_rgb),
camera_info with the calibration's K and its 8 distortion coefficients, and once, latched, camera_pose (PoseStamped
of the optical frame in the world, for recordings: there is no tf2 here).
Parameters: config/camera.yaml (CameraStreamConfig); the geometry comes from config/camera_calibration.yaml.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2

from qdp_common.ros import qos
from qdp_common.ros.convert import MessageError
from qdp_common.ros.joints import joint_positions
from qdp_common.ros.params import declare_config, parameters_checked, reject_unknown_parameters
from qdp_common.ros.runner import run_node
from qdp_franka_sim.core.load import load_sim_config
from qdp_franka_sim.core.mirror import SceneMirror
from qdp_franka_sim.ros.convert import cloth_cloud_arrays
from qdp_perception.core.stream import CameraStreamConfig
from qdp_perception.ros.convert import camera_info_msg, colour_msg, depth_msg, pose_msg

LATEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
"""Only the newest arm posture matters to the renderer."""


class CameraNode(Node):
    """Renders the mirrored scene at the configured sim-time rate."""

    def __init__(self) -> None:
        super().__init__("camera_node", parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.cfg = declare_config(self, CameraStreamConfig)
        reject_unknown_parameters(self)
        sim = load_sim_config(Path(self.cfg.sim_config) if self.cfg.sim_config else None,
                              Path(self.cfg.camera_calibration) if self.cfg.camera_calibration else None)
        calibration = sim.camera.calibration.scaled(self.cfg.image_scale)
        self.camera = calibration.camera()
        self.lens = calibration.lens()
        self.render_camera = self.camera.with_intrinsics(self.lens.padded())
        self.depth_offset_ns = round(self.cfg.depth_stamp_offset_s * 1e9)
        self.noise_std_m = sim.camera.depth_noise_std_m
        self.rng = np.random.default_rng(self.cfg.noise_seed)
        parameters_checked(self)  # the sim config and calibration named load: QDP_CHECK_ONLY stops here
        self.mirror = SceneMirror(sim, self.cfg.render_arm)
        self.period_ns = round(1e9 / self.cfg.rate_hz)
        self.next_ns = 0
        self.q_arm: np.ndarray | None = None
        self.renders = 0
        self.rgb_pub = self.create_publisher(Image, "rgb/image_raw", qos.SENSOR)
        self.rgb_info_pub = self.create_publisher(CameraInfo, "rgb/camera_info", qos.SENSOR)
        self.depth_pub = self.create_publisher(Image, "depth_to_rgb/image_raw", qos.SENSOR)
        self.depth_info_pub = self.create_publisher(CameraInfo, "depth_to_rgb/camera_info", qos.SENSOR)
        pose_pub = self.create_publisher(PoseStamped, "camera_pose", qos.LATCHED)
        pose_pub.publish(pose_msg(self.camera.T_world_cam, 0))
        self.create_subscription(PointCloud2, "cloth/points", self._on_cloth, qos.SENSOR)
        self.create_subscription(JointState, "joint_states", self._on_joints, LATEST)
        k = self.camera.intrinsics
        self.get_logger().info(f"rendering {k.width_px} x {k.height_px} at {self.cfg.rate_hz} Hz sim time")

    def close(self) -> None:
        self.mirror.close()

    def _on_joints(self, msg: JointState) -> None:
        try:
            self.q_arm = joint_positions(msg, self.cfg.robot.joint_prefix)
        except MessageError as exc:
            self.get_logger().error(f"joint state ignored (the arm is drawn where it was): {exc}",
                                    throttle_duration_sec=1.0)

    def _on_cloth(self, msg: PointCloud2) -> None:
        try:
            stamp, vertices, rgba = cloth_cloud_arrays(msg)
        except MessageError as exc:
            self.get_logger().error(f"cloth state ignored: {exc}", throttle_duration_sec=1.0)
            return
        if stamp < self.next_ns - self.period_ns:
            self.next_ns = stamp  # sim time restarted (a new sim process)
        if stamp < self.next_ns:
            return
        self.next_ns = stamp + self.period_ns
        self.mirror.update(vertices, rgba, self.q_arm)
        self._publish(self.mirror.render(self.render_camera), stamp)

    def _publish(self, view, stamp: int) -> None:
        rgb, depth = self.lens.distort(view.rgb), self.lens.distort(view.depth_m, nearest=True)
        if self.noise_std_m > 0:
            depth = (depth + self.rng.normal(0.0, self.noise_std_m, depth.shape)).astype(np.float32)
        frame, depth_stamp = self.cfg.frame_id, stamp + self.depth_offset_ns
        distortion = self.lens.coefficients
        self.rgb_pub.publish(colour_msg(rgb, stamp, frame))
        self.rgb_info_pub.publish(camera_info_msg(self.camera, stamp, frame, distortion))
        self.depth_pub.publish(depth_msg(depth, depth_stamp, frame, self.cfg.depth_encoding))
        self.depth_info_pub.publish(camera_info_msg(self.camera, depth_stamp, frame, distortion))
        self.renders += 1


def main(argv: list[str] | None = None) -> int:
    """Entry point of `camera_node` (`ros2 run qdp_perception camera_node`)."""
    return run_node(CameraNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
