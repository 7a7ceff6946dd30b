"""policy_node with the real camera's interfaces, in process, through its camera input
(qdp_perception.ros.camera_intake, which coverage_node shares): colour and depth of different stamps become one
image, the lens of camera_info is undone, the camera is placed by the calibration file, and an image it cannot read
(a depth encoding other than 16UC1 / 32FC1) is one logged error and no decision; a bad calibration stops the node at
start."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from qdp_common.core.camera import load_camera_calibration

pytestmark = pytest.mark.ros

CAL = load_camera_calibration().scaled(0.25)  # 320 x 180: the shipped lens and pose, cheap maps


def test_a_bad_calibration_stops_policy_node_at_start_naming_the_file(tmp_path: Path, capfd) -> None:
    # first in the module: main() initialises and shuts down rclpy itself, before the `node` fixture does
    from qdp_policy.ros.policy_node import main

    bad = tmp_path / "calibration.yaml"
    bad.write_text("camera_calibration: {width_px: 1280}\n")
    assert main(["policy_node", "--ros-args", "-p", f"camera_calibration:={bad}"]) == 2
    err = capfd.readouterr().err
    assert f"camera calibration {bad}: missing key(s) ['camera_calibration.height_px'" in err


@pytest.fixture(scope="module")
def node(ros_domain: str) -> Iterator:
    import rclpy

    from qdp_policy.ros.policy_node import PolicyNode

    rclpy.init(args=["policy_node_images"])
    made = PolicyNode()
    try:
        yield made
    finally:
        made.destroy_node()
        rclpy.shutdown()


def images(stamp_ns: int, depth_offset_ns: int, encoding: str = "16UC1"):  # -> tuple[Image, Image]
    from qdp_perception.ros.convert import colour_msg, depth_msg

    lens = CAL.lens()
    pinhole = lens.padded()
    rgb = np.zeros((pinhole.height_px, pinhole.width_px, 3), np.uint8)
    rgb[..., 1] = 200
    depth = np.full(rgb.shape[:2], 0.95, np.float32)
    colour = colour_msg(lens.distort(rgb), stamp_ns, "rgb_camera_link")
    depth_image = depth_msg(lens.distort(depth, nearest=True), stamp_ns + depth_offset_ns, "rgb_camera_link", "16UC1")
    depth_image.encoding = encoding  # the bytes stay 16-bit millimetres: only the label differs
    return colour, depth_image


def test_colour_and_depth_a_few_ms_apart_are_one_image(node) -> None:
    from qdp_perception.ros.convert import camera_info_msg

    cam = node.camera
    cam.info = camera_info_msg(CAL.camera(), 0, "rgb_camera_link", CAL.distortion)
    cam.colour.clear()
    cam.depth.clear()
    pairs = [images(k * 500_000_000, 4_000_000) for k in range(3)]
    for colour, depth in pairs:
        cam.colour.append(colour)
        cam.depth.append(depth)
    assert cam.newest_pair() == (pairs[2][0], pairs[2][1], 1_000_000_000)
    cam.depth.pop()  # the newest colour's depth is late: the previous pair is the newest image
    assert cam.newest_pair() == (pairs[1][0], pairs[1][1], 500_000_000)
    cam.colour.clear()
    cam.depth.clear()
    colour, depth = images(0, 20_000_000)  # 20 ms: beyond the 10 ms tolerance
    cam.colour.append(colour)
    cam.depth.append(depth)
    assert cam.newest_pair() is None


def test_the_image_is_undistorted_and_placed_by_the_calibration(node) -> None:
    from qdp_perception.ros.convert import camera_info_msg

    node.camera.info = camera_info_msg(CAL.camera(), 0, "rgb_camera_link", CAL.distortion)
    rgb, depth, camera = node.camera._pinhole_images(*images(0, 4_000_000), 0)
    assert rgb.shape == (180, 320, 3) and depth.shape == (180, 320)
    assert np.array_equal(camera.T_world_cam, load_camera_calibration().camera().T_world_cam)
    assert camera.intrinsics == CAL.intrinsics()
    inner = (slice(20, 160), slice(40, 280))
    assert np.all(rgb[inner][..., 1] == 200) and np.allclose(depth[inner], 0.95, atol=0.0005)
    assert np.isnan(depth[0, 0])  # the lens does not see the pinhole corner: no reading, never 0 m


def test_a_depth_image_in_another_encoding_is_one_error_and_no_decision(node, capfd) -> None:
    from qdp_perception.ros.convert import camera_info_msg

    node.camera.info = camera_info_msg(CAL.camera(), 0, "rgb_camera_link", CAL.distortion)
    capfd.readouterr()
    for k in range(3):
        assert node.camera._pinhole_images(*images(k, 4_000_000, encoding="mono16"), k) is None
    err = capfd.readouterr().err
    assert err.count("depth image encoding 'mono16' cannot be read: expected 16UC1 (millimetres") == 1, err
    assert node.camera._pinhole_images(*images(5, 4_000_000), 5) is not None  # a good image is read again at once
