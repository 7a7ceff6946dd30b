"""A node's camera input, as the Azure Kinect ROS driver gives it: colour, registered depth and camera_info, with the
arm's `joint_states` for the self-filter. Used by policy_node and coverage_node, so both read a camera alike.

- Colour and depth are paired by nearest stamp within a tolerance (qdp_perception.core.intake.nearest_pair).
- A pair is undistorted once (the camera_info's `rational_polynomial` lens, LensDistortion) and placed in the robot's
  frame by the calibration file's T_base_camera (qdp_perception.core.intake.base_camera_pose).
- Depth in 16UC1 [mm] or 32FC1 [m]; 0 is no reading in both (qdp_perception.ros.convert.depth_array).
- Joint states are read by name with the configured prefix (`panda`, `fr3`), extra joints ignored.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, JointState

from qdp_common.core.camera import Camera
from qdp_common.ros import qos
from qdp_common.ros.convert import MessageError, ns_from_time
from qdp_common.ros.joints import joint_positions
from qdp_perception.core.intake import nearest_pair
from qdp_perception.ros.convert import ImageError, depth_array, lens_from_info, rgb_array

IMAGES_KEPT = 4
"""Colour and depth images kept for pairing, each (the newest)."""

Images = tuple[np.ndarray, np.ndarray, Camera]
"""An undistorted pair: RGB (H, W, 3) uint8, depth [m] (NaN = no reading) and its pinhole camera in the base frame."""


class CameraIntake:
    """The camera topics of `node` (rgb/image_raw, depth_to_rgb/image_raw, rgb/camera_info) and its `joint_states`;
    `on_image` is called after each image arrives. `unreadable` names what an unreadable pair costs, for the log
    ("no decision")."""

    def __init__(self, node: Node, T_base_camera: np.ndarray, pair_tolerance_s: float, joint_prefix: str,
                 self_filter: bool, on_image: Callable[[], None], unreadable: str) -> None:
        self.node, self.T_base_camera = node, T_base_camera
        self.pair_tolerance_s, self.joint_prefix, self.self_filter = pair_tolerance_s, joint_prefix, self_filter
        self.on_image, self.unreadable = on_image, unreadable
        self.colour: deque[Image] = deque(maxlen=IMAGES_KEPT)
        self.depth: deque[Image] = deque(maxlen=IMAGES_KEPT)
        self.info: CameraInfo | None = None
        self.lens = None  # LensDistortion of `info`, made again when it changes
        self.q_arm: np.ndarray | None = None
        self._problem = ""
        self._undistorted: tuple[int, Images | None] = (-1, None)  # (colour stamp [ns], that pair's images)
        node.create_subscription(Image, "rgb/image_raw", lambda m: self._on_image(self.colour, m), qos.SENSOR)
        node.create_subscription(Image, "depth_to_rgb/image_raw", lambda m: self._on_image(self.depth, m), qos.SENSOR)
        node.create_subscription(CameraInfo, "rgb/camera_info", self._on_info, qos.SENSOR)
        self.joints_sub = node.create_subscription(JointState, "joint_states", self._on_joints,
                                                   QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))

    def _on_info(self, msg: CameraInfo) -> None:
        self.info = msg

    def _on_joints(self, msg: JointState) -> None:
        try:
            self.q_arm = joint_positions(msg, self.joint_prefix)
        except MessageError as exc:
            self.node.get_logger().error(f"joint state ignored: {exc}", throttle_duration_sec=1.0)

    def _on_image(self, kept: deque[Image], msg: Image) -> None:
        kept.append(msg)
        self.on_image()

    def newest_pair(self) -> tuple[Image, Image, int] | None:
        """The newest colour image that has a depth within the tolerance, that depth and the colour's stamp [ns];
        None without one (or before the first camera_info)."""
        if self.info is None:
            return None
        colour_ns = [ns_from_time(m.header.stamp) for m in self.colour]
        depth_ns = [ns_from_time(m.header.stamp) for m in self.depth]
        pair = nearest_pair(colour_ns, depth_ns, round(self.pair_tolerance_s * 1e9))
        if pair is None:
            if len(colour_ns) == len(depth_ns) == IMAGES_KEPT:
                gap_ms = min(abs(c - d) for c in colour_ns for d in depth_ns) / 1e6
                self.node.get_logger().warning(
                    f"no colour image has a depth within image_pair_tolerance_s = {self.pair_tolerance_s} s (the "
                    f"nearest are {gap_ms:.1f} ms apart): raise it if the camera stamps its streams further apart",
                    throttle_duration_sec=5.0)
            return None
        rgb = self.colour[pair[0]]
        return rgb, self.depth[pair[1]], ns_from_time(rgb.header.stamp)

    def seen(self, rgb: Image, depth: Image, stamp: int) -> tuple[Images, np.ndarray | None] | None:
        """The pair's undistorted images (undistorted once per pair) and the arm's posture for the self-filter
        (None with the filter off); None while that posture is on its way (without it the arm would be taken for
        cloth) or when the images cannot be read (the error is logged once per distinct problem)."""
        if self.self_filter and self.q_arm is None and self.joints_sub.get_publisher_count() > 0:
            return None
        if self._undistorted[0] != stamp:
            self._undistorted = (stamp, self._pinhole_images(rgb, depth, stamp))
        images = self._undistorted[1]
        return None if images is None else (images, self.q_arm if self.self_filter else None)

    def _pinhole_images(self, rgb: Image, depth: Image, stamp: int) -> Images | None:
        try:
            lens = lens_from_info(self.info)
            if lens != self.lens:
                self.lens = lens  # its maps are made at its first use, once
            rgb_img, depth_img = rgb_array(rgb), depth_array(depth)
            images = (self.lens.undistort(rgb_img), self.lens.undistort(depth_img, nearest=True))
        except (ImageError, ValueError) as exc:
            if str(exc) != self._problem:
                self._problem = str(exc)
                self.node.get_logger().error(f"{self.unreadable} on the image of t = {stamp / 1e9:.2f} s: {exc}")
            return None
        self._problem = ""
        return (*images, Camera(self.lens.intrinsics, self.T_base_camera))
