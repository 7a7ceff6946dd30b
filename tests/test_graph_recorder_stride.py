"""recorder_node with image_stride 4 as a process: the bag's 320 x 180 images come with a camera_info scaled to
them, so a pixel projected through the bag's K lands on the recorded pixel that saw it; read back with the
independent mcap + mcap_ros2 decoder. Bags qdp writes say ros_distro: jazzy."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from graph_util import Proc, graph_env, spec, wait_for

pytestmark = pytest.mark.ros

STRIDE = 4
FULL_W, FULL_H = 1280, 720
FX, CX, CY = 900.0, 641.3, 362.7


def _full_info():
    from sensor_msgs.msg import CameraInfo

    info = CameraInfo(width=FULL_W, height=FULL_H, distortion_model="rational_polynomial", d=[0.0] * 8)
    info.k = [FX, 0.0, CX, 0.0, FX, CY, 0.0, 0.0, 1.0]
    info.p = [FX, 0.0, CX, -45.0, 0.0, FX, CY, 0.0, 0.0, 0.0, 1.0, 0.0]
    info.roi.x_offset, info.roi.y_offset, info.roi.width, info.roi.height = 10, 20, 1000, 601
    info.header.stamp.sec, info.header.frame_id = 5, "rgb_camera_link"
    return info


def _project(k: list[float], point: np.ndarray) -> np.ndarray:
    K = np.asarray(k, float).reshape(3, 3)
    uvw = K @ point
    return uvw[:2] / uvw[2]


def test_scaled_camera_info_maps_kept_pixels_onto_their_small_indices() -> None:
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import CameraInfo

    from qdp_bringup.ros.recorder_node import scaled_camera_info

    small = deserialize_message(scaled_camera_info(serialize_message(_full_info()), STRIDE), CameraInfo)
    assert (small.width, small.height) == (320, 180)
    assert (small.roi.x_offset, small.roi.y_offset, small.roi.width, small.roi.height) == (3, 5, 250, 151)
    full_k = _full_info().k
    for i, j in ((0, 0), (17, 40), (319, 179)):
        # the ray through the centre of full pixel (4i, 4j), which the strided image keeps as pixel (i, j)
        ray = np.array([(STRIDE * i + 0.5 - CX) / FX, (STRIDE * j + 0.5 - CY) / FX, 1.0])
        assert np.allclose(_project(full_k, ray), [STRIDE * i + 0.5, STRIDE * j + 0.5])
        assert np.allclose(_project(small.k, ray), [i + 0.5, j + 0.5])
    assert small.p[3] == pytest.approx(-45.0 / STRIDE) and small.p[2] == pytest.approx(small.k[2])


def test_recorded_camera_info_matches_the_strided_images(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from sensor_msgs.msg import CameraInfo, Image

    from qdp_common.ros import qos
    from qdp_common.ros.client import private_node

    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    bag = tmp_path / "bag"
    proc = Proc(spec("recorder_node", "qdp_bringup", ["recorder.yaml"],
                     [f"bag_path:={bag}", f"image_stride:={STRIDE}", "image_period_s:=0.0", "drain_s:=1.0"]),
                tmp_path, env)
    frame = np.zeros((FULL_H, FULL_W, 4), np.uint8)
    u, v = 4 * 123, 4 * 77  # a kept pixel, marked
    frame[v, u] = (10, 200, 30, 255)
    try:
        with private_node("stride_test_client") as (node, executor):
            image_pub = node.create_publisher(Image, "rgb/image_raw", qos.SENSOR)
            info_pub = node.create_publisher(CameraInfo, "rgb/camera_info", qos.SENSOR)
            wait_for(lambda: executor.spin_once(timeout_sec=0.05),
                     lambda: image_pub.get_subscription_count() and info_pub.get_subscription_count(), 60.0,
                     "the recorder to subscribe")
            image = Image(width=FULL_W, height=FULL_H, encoding="bgra8", step=FULL_W * 4, data=frame.tobytes())
            image.header = _full_info().header
            image_pub.publish(image)
            info_pub.publish(_full_info())
            flushed = time.monotonic() + 1.0  # reliable: let the writer deliver before this context goes
            wait_for(lambda: executor.spin_once(timeout_sec=0.05), lambda: time.monotonic() > flushed, 10.0, "1 s")
        proc.popen.send_signal(signal.SIGINT)
        assert proc.popen.wait(timeout=30) == 0, proc.output()[-2000:]
    finally:
        proc.stop()
    decoded = {}
    with (bag / "bag.mcap").open("rb") as fh:
        for _s, channel, _m, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            decoded[channel.topic] = msg
    image, info = decoded["/rgb/image_raw"], decoded["/rgb/camera_info"]
    assert (image.width, image.height) == (info.width, info.height) == (320, 180)
    small = np.frombuffer(bytes(image.data), np.uint8).reshape(image.height, image.width, 4)
    ray = np.array([(u + 0.5 - CX) / FX, (v + 0.5 - CY) / FX, 1.0])  # the ray through the marked pixel's centre
    col, row = np.floor(_project(list(info.k), ray)).astype(int)
    assert tuple(small[row, col]) == (10, 200, 30, 255), "the bag's K projects the ray onto the pixel that saw it"
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["ros_distro"] == "jazzy"
