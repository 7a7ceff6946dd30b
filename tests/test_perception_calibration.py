"""The camera's calibration file (config/camera_calibration.yaml): the one source of the camera's geometry for the
sim's camera, training and policy_node; every key required, each error naming the file, the key and what is
expected."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from qdp_common.config import ConfigError
from qdp_common.core.camera import (
    CameraCalibration,
    CameraCalibrationError,
    load_camera_calibration,
    rotation_from_xyzw,
    top_down_pose,
)
from qdp_common.paths import config_dir
from qdp_common.workspace import Workspace
from qdp_franka_sim.core.load import load_profiled_sim_config, load_sim_config

SHIPPED = config_dir() / "camera_calibration.yaml"


def shipped_doc() -> dict:
    return yaml.safe_load(SHIPPED.read_text())


def write(tmp_path: Path, doc: object) -> Path:
    path = tmp_path / "calibration.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_the_shipped_calibration_is_the_top_down_camera_with_a_kinect_like_lens() -> None:
    cal = load_camera_calibration()
    assert (cal.width_px, cal.height_px, cal.fx_px, cal.cx_px, cal.cy_px) == (1280, 720, 605.0, 640.0, 360.0)
    assert cal.distortion_model == "rational_polynomial" and len(cal.distortion) == 8 and any(cal.distortion)
    # bit for bit the pose training rendered with before the calibration file held it
    assert np.array_equal(cal.camera().T_world_cam, top_down_pose(Workspace().centre_xy_m, 1.0))
    default = CameraCalibration()  # the code's defaults (tests, files that load none): the same camera, no lens
    assert cal.intrinsics() == default.intrinsics() and not any(default.distortion)
    assert np.array_equal(cal.camera().T_world_cam, default.camera().T_world_cam)


def test_the_sim_and_its_bringup_profile_take_the_camera_from_the_calibration(tmp_path: Path) -> None:
    doc = shipped_doc()
    doc["camera_calibration"]["fx_px"] = 500.0
    doc["camera_calibration"]["T_base_camera"]["xyz_m"] = [0.5, 0.1, 1.2]
    sim = load_sim_config(calibration=write(tmp_path, doc))
    assert sim.camera.calibration.fx_px == 500.0
    assert sim.camera.policy_camera().T_world_cam[:3, 3].tolist() == [0.5, 0.1, 1.2]
    assert load_sim_config().camera.calibration == load_camera_calibration()
    assert load_profiled_sim_config().camera.calibration == load_camera_calibration()


def test_sim_yaml_cannot_hold_the_cameras_geometry(tmp_path: Path) -> None:
    text = (config_dir() / "sim.yaml").read_text().replace("      policy_side_px: 128",
                                                           "      policy_side_px: 128\n      fx_px: 605.0")
    path = tmp_path / "sim.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"camera: unknown key\(s\) \['fx_px'\] for CameraConfig; allowed: "
                                          r"\['depth_noise_std_m', 'policy_side_px'\]"):
        load_sim_config(path)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda d: d["camera_calibration"].pop("fx_px"), r"missing key\(s\) \['camera_calibration.fx_px'\]"),
        (lambda d: d["camera_calibration"]["T_base_camera"].pop("quaternion_xyzw"),
         r"missing key\(s\) \['camera_calibration.T_base_camera.quaternion_xyzw'\]"),
        (lambda d: d["camera_calibration"].update(distortion=[0.1, 0.0, 0.0]),
         r"distortion \[0.1, 0.0, 0.0\] must be 8 finite numbers k1 k2 p1 p2 k3 k4 k5 k6"),
        (lambda d: d["camera_calibration"].update(distortion_model="equidistant"),
         r"distortion_model: 'equidistant' is not one of \['rational_polynomial'\]"),
        (lambda d: d["camera_calibration"]["T_base_camera"].update(quaternion_xyzw=[0.0, 0.0, 0.0, 2.0]),
         r"quaternion_xyzw \[0.0, 0.0, 0.0, 2.0\] must be 4 finite numbers x y z w of norm 1"),
        (lambda d: d["camera_calibration"]["T_base_camera"].update(xyz_m=[0.5, 0.0]),
         r"T_base_camera.xyz_m: expected 3 items, got 2"),
        (lambda d: d["camera_calibration"].update(fy_px="605"), r"fy_px: expected float, got str '605'"),
        (lambda d: d["camera_calibration"].update(skew=0.0), r"unknown key\(s\) \['skew'\]"),
        (lambda d: d.update(camera_calibration=None), r"no mapping under the top-level key 'camera_calibration'"),
    ],
)
def test_a_malformed_calibration_is_one_error_naming_the_file_and_the_key(tmp_path: Path, edit, match: str) -> None:
    doc = shipped_doc()
    edit(doc)
    path = write(tmp_path, doc)
    with pytest.raises(CameraCalibrationError, match=match) as info:
        load_camera_calibration(path)
    assert str(path) in str(info.value)
    assert "expected camera_calibration: {width_px" in str(info.value)  # what a good file holds


def test_a_missing_calibration_names_the_file_and_what_it_should_hold(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere.yaml"
    with pytest.raises(CameraCalibrationError, match=rf"camera calibration {missing} cannot be read .*expected a "
                                                     r"YAML file camera_calibration: \{width_px"):
        load_camera_calibration(missing)
    with pytest.raises(CameraCalibrationError, match="nowhere.yaml cannot be read"):
        load_sim_config(calibration=missing)


def test_a_quaternion_gives_its_rotation_and_a_tilt_survives() -> None:
    half = np.sqrt(0.5)
    assert np.array_equal(rotation_from_xyzw((0.0, 0.0, half, half)), [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    tilt = rotation_from_xyzw((np.sin(0.01), 0.0, 0.0, np.cos(0.01)))  # 0.02 rad about x
    np.testing.assert_allclose(tilt, [[1, 0, 0], [0, np.cos(0.02), -np.sin(0.02)], [0, np.sin(0.02), np.cos(0.02)]],
                               atol=1e-15)
