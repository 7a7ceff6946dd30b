"""Depth and camera_info as the Azure Kinect ROS driver writes them: depth_to_rgb/image_raw 16UC1 [mm] (its default)
or 32FC1 [m], 0 = no reading in both (never NaN); camera_info rational_polynomial with 8 coefficients."""

from __future__ import annotations

import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo, Image

from qdp_common.core.camera import CameraConfig, load_camera_calibration
from qdp_common.workspace import Workspace
from qdp_perception.core.cloth_view import policy_view
from qdp_perception.core.stream import CameraStreamConfig
from qdp_perception.ros.convert import (
    ImageError,
    camera_info_msg,
    depth_array,
    depth_msg,
    float_image_msg,
    lens_from_info,
)


def depth_with_holes() -> np.ndarray:
    depth = np.random.default_rng(0).uniform(0.9, 1.1, (6, 10)).astype(np.float32)
    depth[1, 2] = np.nan
    depth[3, 4] = 0.0
    return depth


def test_the_cameras_default_depth_is_the_drivers() -> None:
    assert CameraStreamConfig().depth_encoding == "16UC1"


@pytest.mark.parametrize("encoding", ["16UC1", "32FC1"])
def test_no_reading_is_zero_on_the_wire_and_nan_once_read(encoding: str) -> None:
    depth = depth_with_holes()
    msg = depth_msg(depth, 7, "rgb_camera_link", encoding)
    wire = np.frombuffer(msg.data, np.uint16 if encoding == "16UC1" else np.float32).reshape(6, 10)
    assert np.all(np.isfinite(wire)) and wire[1, 2] == 0 and wire[3, 4] == 0
    back = depth_array(msg)
    assert np.isnan(back[1, 2]) and np.isnan(back[3, 4])
    valid = np.isfinite(depth) & (depth > 0)
    assert np.all(np.isfinite(back[valid]))
    np.testing.assert_allclose(back[valid], depth[valid], atol=0.0005 + 1e-7 if encoding == "16UC1" else 0.0)


def test_a_drivers_32fc1_zero_is_no_reading_not_cloth_at_0_m() -> None:
    """A 32FC1 frame from the driver: metres with 0.0 where the sensor saw nothing. Read as 0 m those pixels
    would stand a metre above the table: cloth, for the depth-based mask."""
    camera = CameraConfig().camera()
    table = np.full((720, 1280), 1.0, np.float32)
    table[300:420, 560:720] = 0.0  # no reading
    msg = Image(height=720, width=1280, encoding="32FC1", is_bigendian=0, step=4 * 1280)
    msg.data = table.tobytes()
    obs = policy_view(np.zeros((720, 1280, 3), np.uint8), depth_array(msg), camera, 128, Workspace())
    assert not obs.cloth_mask.any()


def test_big_endian_16uc1_is_read_in_its_byte_order() -> None:
    mm = np.array([[1000, 0, 1234]], ">u2")
    msg = Image(height=1, width=3, encoding="16UC1", is_bigendian=1, step=6)
    msg.data = mm.tobytes()
    back = depth_array(msg)
    assert back[0, 0] == pytest.approx(1.0) and np.isnan(back[0, 1]) and back[0, 2] == pytest.approx(1.234)


@pytest.mark.parametrize("encoding", ["mono16", "8UC1", "rgb8", "64FC1"])
def test_another_depth_encoding_is_one_error_naming_what_is_expected(encoding: str) -> None:
    msg = Image(height=2, width=2, encoding=encoding, is_bigendian=0, step=4)
    msg.data = bytes(8)
    with pytest.raises(ImageError, match=rf"depth image encoding '{encoding}' cannot be read: expected 16UC1 "
                                         r"\(millimetres, the Azure Kinect ROS driver's default\) or 32FC1 \(metres\), "
                                         r"0 = no reading"):
        depth_array(msg)


def test_views_keep_nan_where_depth_would_not() -> None:
    q = np.array([[np.nan, 0.5]], np.float32)
    back = np.frombuffer(float_image_msg(q, 0, "policy_view").data, np.float32)
    assert np.isnan(back[0]) and back[1] == 0.5


def test_camera_info_carries_the_lens_and_gives_it_back() -> None:
    cal = load_camera_calibration()
    info = camera_info_msg(cal.camera(), 5, "rgb_camera_link", cal.distortion)
    assert info.distortion_model == "rational_polynomial" and list(info.d) == list(cal.distortion)
    assert lens_from_info(info) == cal.lens()


def test_plumb_bob_is_the_rational_model_without_k4_k6_and_other_models_are_refused() -> None:
    info = camera_info_msg(CameraConfig().camera(), 0, "f")
    info.distortion_model, info.d = "plumb_bob", [0.1, -0.2, 0.001, 0.002, 0.05]
    assert lens_from_info(info).coefficients == (0.1, -0.2, 0.001, 0.002, 0.05, 0.0, 0.0, 0.0)
    info.distortion_model, info.d = "equidistant", [0.1, 0.0, 0.0, 0.0]
    with pytest.raises(ImageError, match=r"distortion_model 'equidistant' with 4 coefficients cannot be undone: "
                                         r"expected rational_polynomial \(8: k1 k2 p1 p2 k3 k4 k5 k6\) or plumb_bob"):
        lens_from_info(info)
    info = CameraInfo(width=1280, height=720, distortion_model="rational_polynomial", d=[0.1] * 5)
    with pytest.raises(ImageError, match="with 5 coefficients"):
        lens_from_info(info)
