"""coverage_node on the Azure Kinect driver's shapes, with no simulator: the test publishes a table with a raised square
of cloth (16UC1 depth in millimetres, 0 where the sensor has no reading, its stamp 4 ms after the colour's) and the
node publishes that state's coverage on `perception/coverage`, the value its core computes from the same images and
the square's area within a few percent. Its `period_s` is live (a set is in force at the next measurement) and its
other parameters are read-only, refused as ros2cli refuses them."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest
from ros2cli_util import ros2

from graph_util import Proc, graph_env, spec, wait_for

pytestmark = pytest.mark.ros

FLAT_AREA_M2 = 0.25
SQUARE_PX = 60
"""Side of the cloth square in the 320 x 180 image [px] (about 0.37 m at the shipped camera's height)."""
DEPTH_OFFSET_NS = 4_000_000


def _images(camera):
    """RGB, depth [m] (NaN = no reading) of the table with the square raised 5 mm at the image's centre."""
    k = camera.intrinsics
    table_m = camera.T_world_cam[2, 3]
    depth = np.full((k.height_px, k.width_px), table_m, dtype=np.float32)
    rows = slice(k.height_px // 2 - SQUARE_PX // 2, k.height_px // 2 + SQUARE_PX // 2)
    cols = slice(k.width_px // 2 - SQUARE_PX // 2, k.width_px // 2 + SQUARE_PX // 2)
    depth[rows, cols] = table_m - 0.005
    depth[:4, :] = np.nan  # no reading: sent as 0 mm, read as NaN, never as cloth at 0 m
    rgb = np.full((k.height_px, k.width_px, 3), 90, dtype=np.uint8)
    rgb[rows, cols] = (200, 40, 40)
    return rgb, depth


def test_coverage_node_measures_the_drivers_images_and_its_period_is_live(tmp_path: Path) -> None:
    from sensor_msgs.msg import CameraInfo, Image

    from qdp_common.core.camera import load_camera_calibration
    from qdp_common.ros import qos
    from qdp_common.ros.client import private_node
    from qdp_common.workspace import Workspace
    from qdp_interfaces.msg import ClothCoverage
    from qdp_perception.core.camera_coverage import observation_coverage
    from qdp_perception.core.cloth_view import ClothViewer
    from qdp_perception.ros.convert import camera_info_msg, colour_msg, depth_msg

    camera = load_camera_calibration().scaled(0.25).camera()
    rgb, depth = _images(camera)
    expected = observation_coverage(ClothViewer(128, Workspace()).observe(rgb, depth, camera), FLAT_AREA_M2)
    k = camera.intrinsics
    side_m = SQUARE_PX * camera.T_world_cam[2, 3] / k.fx_px
    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    proc = Proc(spec("coverage_node", "qdp_perception", ["coverage.yaml"],
                     [f"cloth_flat_area_m2:={FLAT_AREA_M2}", "period_s:=5.0"]), tmp_path, env)
    try:
        with private_node("coverage_node_test_client") as (node, executor):
            measured: list = []
            node.create_subscription(ClothCoverage, "perception/coverage", measured.append, qos.EVENTS)
            pubs = {topic: node.create_publisher(kind, topic, qos.SENSOR) for topic, kind in
                    (("rgb/image_raw", Image), ("depth_to_rgb/image_raw", Image), ("rgb/camera_info", CameraInfo))}

            def spin() -> None:
                executor.spin_once(timeout_sec=0.05)

            def send(stamp_s: float) -> None:
                ns = round(stamp_s * 1e9)
                pubs["rgb/camera_info"].publish(camera_info_msg(camera, ns, "rgb_camera_link"))
                pubs["rgb/image_raw"].publish(colour_msg(rgb, ns, "rgb_camera_link"))
                pubs["depth_to_rgb/image_raw"].publish(depth_msg(depth, ns + DEPTH_OFFSET_NS, "rgb_camera_link",
                                                                 "16UC1"))
                for _ in range(4):
                    spin()

            wait_for(spin, lambda: all(p.get_subscription_count() for p in pubs.values()), 60.0,
                     "coverage_node to subscribe to the camera")
            t = 0.0
            while not measured and t < 60.0:  # until the first pair gets through (the first is measured at once)
                send(t)
                t += 0.1
            first = round(t * 10) / 10  # image time after the first measurement [s]
            for i in range(10):  # 1 s of image time at period 5 s: nothing more
                send(first + 0.1 * i)
            settle = time.monotonic() + 1.0
            while time.monotonic() < settle:  # measurements still on their way arrive
                spin()
            assert len(measured) == 1, [m.header.stamp for m in measured]

            done = ros2("param", "set", "/coverage_node", "period_s", "0.0")
            assert (done.returncode, done.stdout, done.stderr) == (0, "Set parameter successful\n", ""), done
            later = first + 10.0
            for i in range(6):
                send(later + 0.1 * i)
            wait_for(spin, lambda: len(measured) >= 4, 30.0, "a measurement of each pair at period 0")
            refused = ros2("param", "set", "/coverage_node", "view_side_px", "64")
            assert refused.stderr == "Setting parameter failed: Trying to set a read-only parameter: view_side_px.\n"
    finally:
        assert proc.stop() == 0, proc.output()[-3000:]
    assert "parameters in force: period_s 5.0 -> 0.0" in proc.output()
    for m in measured:
        assert m.coverage == pytest.approx(expected, abs=1e-6) and m.flat_area_m2 == pytest.approx(FLAT_AREA_M2)
        assert m.header.frame_id == "rgb_camera_link"
    assert measured[0].covered_area_m2 == pytest.approx(side_m ** 2, rel=0.08), (measured[0], side_m ** 2)
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in measured]
    assert stamps == sorted(set(stamps)), stamps  # each pair once, in order
    # after the set: the newest pair already received (image time before `later`) at most, then every new one
    assert sum(s >= later - 1e-6 for s in stamps[1:]) >= len(stamps) - 2 >= 3, (stamps, later)
