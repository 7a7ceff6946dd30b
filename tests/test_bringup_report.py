"""qdp_bag_report turns a bag into a picture with one row per goal and prints coverage per step."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

pytestmark = pytest.mark.ros


def _write_bag(path: Path, end: bool = True) -> None:
    from rclpy.serialization import serialize_message

    from qdp_bringup.core.bag import BagWriter
    from qdp_common.core.camera import CameraCalibration
    from qdp_common.ros.convert import time_from_ns
    from qdp_interfaces.msg import PolicyEpisodeEnd, PrimitiveStatus
    from qdp_perception.ros.convert import camera_info_msg, colour_msg
    from qdp_primitives.core.primitives import PrimitiveGoal
    from qdp_primitives.ros.convert import goal_msg, status_msg

    writer = BagWriter(path)
    camera = CameraCalibration().scaled(0.1).camera()  # 128 x 72
    writer.write("/rgb/camera_info", "sensor_msgs/msg/CameraInfo", 0,
                 serialize_message(camera_info_msg(camera, 0, "f")))
    for k, t in enumerate((1, 5, 9)):
        frame = np.full((72, 128, 3), 40 * k, np.uint8)
        stamp = t * 10**9
        writer.write("/rgb/image_raw", "sensor_msgs/msg/Image", stamp, serialize_message(colour_msg(frame, stamp, "f")))
    goal = PrimitiveGoal("pick_and_place", np.array([0.5, 0.0, 0.0]), np.array([0.6, 0.0, 0.0]), 0.1, 10.0)
    msg = goal_msg(goal, "ep/000", 2 * 10**9, 1 * 10**9, (30, 40), (60, 20))
    writer.write("/primitive_goal", "qdp_interfaces/msg/PrimitiveGoal", 2 * 10**9, serialize_message(msg))
    done = status_msg("ep/000", PrimitiveStatus.SUCCEEDED, 4 * 10**9, coverage=(0.25, 0.5))
    done.header.stamp = time_from_ns(4 * 10**9)
    writer.write("/primitive_status", "qdp_interfaces/msg/PrimitiveStatus", 4 * 10**9, serialize_message(done))
    if end:
        msg = PolicyEpisodeEnd(episode_id="ep", reason=PolicyEpisodeEnd.NO_GAIN_EXPECTED, interactions=1,
                               detail="no move is expected to help (the greedy move's Q3 0.010 < 0.2)",
                               coverage_start=0.25, coverage_final=0.5, q_greedy=0.01, q_threshold=0.2)
        msg.header.stamp = time_from_ns(6 * 10**9)
        writer.write("/policy/episode_end", "qdp_interfaces/msg/PolicyEpisodeEnd", 6 * 10**9, serialize_message(msg))
    writer.close()


def test_report_pairs_each_goal_with_its_frames_and_prints_coverage(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from qdp_bringup.core.report import main, read_run

    bag = tmp_path / "bag"
    _write_bag(bag)
    run = read_run(bag)
    assert len(run.steps) == 1 and run.full_width_px == 128
    step = run.steps[0]
    assert step.before[0] == 1 * 10**9, "the frame the goal was decided on"
    assert step.after[0] == 5 * 10**9, "the first frame after the final status"
    out = tmp_path / "report.png"
    assert main([str(bag), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "step 0: coverage 0.250" in text and "SUCCEEDED 0.250 -> 0.500" in text
    assert "ended after 1 interactions: no move is expected to help (the greedy move's Q3 0.010 < 0.2)" in text
    assert run.end.reason == "no_gain_expected"
    image = cv2.imread(str(out))
    assert image is not None and image.shape[1] == 960 and image.shape[0] > 400


def test_a_bag_without_the_policys_end_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from qdp_bringup.core.report import main

    _write_bag(tmp_path / "bag", end=False)
    assert main([str(tmp_path / "bag"), "--out", str(tmp_path / "r.png")]) == 0
    assert "the bag holds no policy/episode_end" in capsys.readouterr().out
