"""Coverage from the camera (qdp_perception.core.camera_coverage), what policy_node decides on: hand-computed on a
synthetic view; the arm never counts as cloth (PolicyRunner.observe with the self-filter); it agrees with the sim's
mesh coverage on a crumpled evaluation cloth; C_max comes from the parameter, else from the episode's cloth size."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from qdp_common.core.camera import CameraConfig
from qdp_common.core.robot import HOME_Q
from qdp_common.workspace import Workspace
from qdp_perception.core.camera_coverage import cloth_flat_area_m2, observation_coverage
from qdp_perception.core.cloth_view import policy_view

CAMERA = CameraConfig().policy_camera()  # 128 x 128, the shipped pose: 1 m above the table, looking down
TABLE_M = float(CAMERA.T_world_cam[2, 3])


def view(depth_m: np.ndarray):  # -> Observation
    return policy_view(np.zeros((*depth_m.shape, 3), np.uint8), depth_m, CAMERA, 128, Workspace())


def test_each_cloth_pixel_counts_with_its_footprint() -> None:
    depth = np.full((128, 128), TABLE_M, np.float32)
    depth[40:60, 50:80] = TABLE_M - 0.01  # 600 px of cloth 1 cm above the table
    depth[0, 0] = np.nan  # no reading: not cloth
    k = CAMERA.intrinsics
    expected = 600 * ((TABLE_M - 0.01) / k.fx_px) * ((TABLE_M - 0.01) / k.fy_px) / 0.25
    assert observation_coverage(view(depth), 0.25) == pytest.approx(expected, rel=1e-5)
    assert observation_coverage(view(np.full((128, 128), TABLE_M, np.float32)), 0.25) == 0.0


def test_the_arm_is_not_counted_as_cloth(tmp_path: Path) -> None:
    from qdp_perception.core.self_filter import RobotSelfFilter
    from qdp_policy.core.inference import PolicyRunner, write_untrained_checkpoint

    runner = PolicyRunner.from_checkpoint(write_untrained_checkpoint(tmp_path / "untrained.pt"), "cpu")
    arm = RobotSelfFilter(margin_px=0).mask(np.array(HOME_Q), CAMERA)
    assert 100 < arm.sum() and not arm[54:74, 54:74].any()  # the arm stands at the view's edge, not its centre
    depth = np.full((128, 128), TABLE_M, np.float32)
    depth[54:74, 54:74] = TABLE_M - 0.005
    cloth_only = observation_coverage(view(depth), 0.25)
    depth[arm] = 0.7
    rgb = np.zeros((128, 128, 3), np.uint8)
    filtered = observation_coverage(runner.observe(rgb, depth, CAMERA, np.array(HOME_Q)), 0.25)
    unfiltered = observation_coverage(runner.observe(rgb, depth, CAMERA), 0.25)
    assert filtered == pytest.approx(cloth_only, rel=1e-6)
    assert unfiltered > cloth_only + 0.05  # without the filter the arm would count


def test_the_camera_agrees_with_the_mesh_on_a_crumpled_evaluation_cloth() -> None:
    from qdp_policy.core.env import ClothEnv
    from qdp_policy.core.evaluation import EVAL_SETS
    from qdp_policy.core.train_config import load_train_config

    cfg = load_train_config()
    with ClothEnv(cfg.sim_config(), cfg.primitives(), cfg.net.image_side_px) as env:
        obs = env.reset(np.random.default_rng(EVAL_SETS["normal"][1] * 1000))
        truth = env.coverage()
        camera = observation_coverage(obs, env.world.cloth_params.flat_area_m2)
    assert truth < 0.8  # crumpled
    assert camera == pytest.approx(truth, abs=0.02)


def test_the_flat_area_is_the_parameter_else_the_episode_s_cloth_size() -> None:
    assert cloth_flat_area_m2(0.3, 0.5, 0.5) == 0.3
    assert cloth_flat_area_m2(0.0, 0.4, 0.5) == pytest.approx(0.2)
    for width, length in ((0.0, 0.0), (math.nan, 0.5)):
        with pytest.raises(ValueError, match=r"cloth_flat_area_m2 is 0 and the episode gives no cloth size.*"
                                             r"`-p cloth_flat_area_m2:=AREA`"):
            cloth_flat_area_m2(0.0, width, length)
