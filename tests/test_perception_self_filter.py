"""The robot self-filter (qdp_perception.core.self_filter) and mask_robot: the arm out of the policy's view.

The Panda stands in the top-down camera's view even at its ready posture; its depth stands above the table, so
the depth-based cloth mask took it for cloth and the policy, trained without an arm in view, chose other moves.
The filter draws the robot's meshes from its kinematics, with no physics engine; the simulator's renderer
(PyBullet's, as bench/self_filter.py runs it) is the reference it is checked against here.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from qdp_common.core.robot import HOME_Q
from qdp_franka_sim.core.config import PhysicsConfig, SimConfig
from qdp_franka_sim.core.world import ClothWorld, render_tiny
from qdp_perception.core.cloth_view import mask_robot, policy_view
from qdp_perception.core.self_filter import RobotSelfFilter, fill_triangles

from arm_util import arm_sim_config
from bench_util import load_bench

FAST = SimConfig(physics=PhysicsConfig(grid_per_edge=6, time_step_s=0.0025))
ARM = arm_sim_config(6, FAST)
BENT = (0.4, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785)
MIN_IOU = 0.99
"""Least IoU with the simulator's rendered arm, margin 0, policy view: bench/self_filter.py measured 0.9953 at
worst over 100 poses (edge pixels where the two rasterisers round differently); a 0.02 rad error in one joint,
or the camera half a pixel off, falls below it (checked here)."""
MAX_PIXELS_DIFFERING = 10
"""Most pixels in one mask only: the same measurement found 5 at worst (of 700 to 3 000 arm pixels)."""


@pytest.fixture(scope="module")
def self_filter():
    with RobotSelfFilter(margin_px=0) as f:
        yield f


def _arm_world_seg(q: tuple[float, ...]) -> tuple[np.ndarray, ClothWorld]:
    world = ClothWorld(ARM)
    world.reset(FAST.cloth.sample(np.random.default_rng(0)))
    world.panda.reset(q)
    camera = ARM.camera.policy_camera()
    return render_tiny(world.client, camera)[2] == world.panda.body, world


@pytest.fixture(scope="module")
def reference():
    bench = load_bench("self_filter")
    renderer = bench.PyBulletReference()
    yield renderer, bench.agreement
    renderer.close()


def test_the_mask_agrees_with_the_simulators_rendered_arm(self_filter: RobotSelfFilter, reference) -> None:
    renderer, agreement = reference
    camera = ARM.camera.policy_camera()
    rng = np.random.default_rng(3)
    poses = [np.array(HOME_Q), np.array(BENT)] + [np.array(HOME_Q) + rng.normal(0.0, 0.2, 7) for _ in range(3)]
    for q in poses:
        truth = renderer.mask(q, camera)
        mask = self_filter.mask(q, camera)
        assert mask.shape == (camera.intrinsics.height_px, camera.intrinsics.width_px)
        assert truth.sum() > 100  # the arm is in view, even at the ready posture
        iou, differing = agreement(mask, truth)
        assert iou >= MIN_IOU and differing <= MAX_PIXELS_DIFFERING, (q, iou, differing)
    # What the test can tell apart: a joint 0.02 rad off, the camera half a pixel off.
    off = np.array(BENT) + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.02, 0.0])
    assert agreement(self_filter.mask(off, camera), renderer.mask(np.array(BENT), camera))[0] < MIN_IOU
    k = camera.intrinsics
    shifted = camera.with_intrinsics(dataclasses.replace(k, cx_px=k.cx_px + 0.5))
    assert agreement(self_filter.mask(np.array(BENT), shifted), renderer.mask(np.array(BENT), camera))[0] < MIN_IOU


def test_with_its_margin_the_filter_covers_the_arm_seen_in_the_world() -> None:
    """In the world with the cloth and the table, every pixel the renderer gives to the arm is filtered out."""
    camera = ARM.camera.policy_camera()
    with RobotSelfFilter() as f:
        for q in (HOME_Q, BENT):
            truth, world = _arm_world_seg(q)
            world.close()
            mask = f.mask(np.array(q), camera)
            assert truth.sum() > 100 and (mask & truth).sum() == truth.sum()
        other = f.mask(np.array(BENT), camera)
        assert (other != f.mask(np.array(HOME_Q), camera)).sum() > 50  # the mask follows the joints


def test_triangles_fill_the_pixels_whose_centres_they_cover() -> None:
    uv = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0], [9.6, 9.6], [9.9, 9.6], [9.6, 9.9]])
    # Two triangles of one square, one wound each way, and one sliver that covers no pixel centre.
    mask = fill_triangles(uv, np.array([[0, 1, 2], [1, 2, 3], [4, 5, 6]]), 12, 12)
    expected = np.zeros((12, 12), bool)
    expected[:4, :4] = True
    assert np.array_equal(mask, expected)
    # Overlapping triangles add up (no even-odd cancelling), and the image's edges clip them.
    big = np.array([[-5.0, -5.0], [30.0, -5.0], [-5.0, 30.0]])
    assert fill_triangles(np.concatenate([big, big]), np.array([[0, 1, 2], [3, 4, 5]]), 12, 12).all()


def test_the_margin_grows_the_mask_and_bad_input_is_named() -> None:
    camera = ARM.camera.policy_camera()
    with RobotSelfFilter(margin_px=0) as tight, RobotSelfFilter(margin_px=2) as wide:
        a, b = tight.mask(np.array(HOME_Q), camera), wide.mask(np.array(HOME_Q), camera)
        assert (a & ~b).sum() == 0 and b.sum() > a.sum()
        with pytest.raises(ValueError, match="7 finite angles"):
            wide.mask(np.array([0.0, np.nan, 0, 0, 0, 0, 0]), camera)
        with pytest.raises(ValueError, match="7 finite angles"):
            wide.mask(np.zeros(6), camera)
    with pytest.raises(ValueError, match="margin"):
        RobotSelfFilter(margin_px=-1)


def test_masking_the_arm_gives_the_view_without_it() -> None:
    """The same cloth seen in a world with the arm and in one without: unfiltered, the arm's pixels count as
    cloth; filtered, the two observations are the same."""
    rng = np.random.default_rng(5)
    cloth = FAST.cloth.sample(rng)
    worlds = {"fast": ClothWorld(FAST), "arm": ClothWorld(ARM)}
    worlds["fast"].reset(cloth)
    worlds["arm"].reset(cloth, worlds["fast"].vertices())
    camera = FAST.camera.policy_camera()
    obs = {}
    for name, world in worlds.items():
        view = world.render(camera)
        obs[name] = policy_view(view.rgb, view.depth_m, camera, camera.intrinsics.width_px, FAST.workspace)
    q = worlds["arm"].panda.joint_state().q_rad
    for world in worlds.values():
        world.close()
    extra = obs["arm"].cloth_mask & ~obs["fast"].cloth_mask
    assert extra.sum() > 100  # the arm taken for cloth
    with RobotSelfFilter() as f:
        robot = f.mask(q, obs["arm"].camera)
    filtered = mask_robot(obs["arm"], robot)
    assert np.array_equal(filtered.cloth_mask, obs["fast"].cloth_mask)
    assert np.abs(filtered.gray - obs["fast"].gray).max() < 0.02
    assert np.array_equal(filtered.workspace_mask, obs["arm"].workspace_mask)
    assert mask_robot(obs["fast"], np.zeros_like(robot)) is obs["fast"]  # nothing to filter
    with pytest.raises(ValueError, match="does not match"):
        mask_robot(obs["arm"], robot[:-1])


def test_the_policy_runner_decides_on_the_filtered_kinect_image_as_without_the_arm(tmp_path) -> None:
    """PolicyRunner.decide(..., arm_q_rad) (what policy_node calls with the newest joint_states) on the full
    1280 x 720 image with the arm makes the decision it makes on the same scene without the arm."""
    from qdp_policy.core.inference import PolicyRunner, write_untrained_checkpoint

    cloth = FAST.cloth.sample(np.random.default_rng(7))
    fast, arm = ClothWorld(FAST), ClothWorld(ARM)
    fast.reset(cloth)
    arm.reset(cloth, fast.vertices())
    camera = FAST.camera.camera()
    views = {"fast": fast.render(camera), "arm": arm.render(camera)}
    q = arm.panda.joint_state().q_rad
    fast.close()
    arm.close()
    runner = PolicyRunner.from_checkpoint(write_untrained_checkpoint(tmp_path / "u.pt"), device="cpu",
                                          workspace=FAST.workspace)
    plain = runner.decide(views["fast"].rgb, views["fast"].depth_m, camera)
    filtered = runner.decide(views["arm"].rgb, views["arm"].depth_m, camera, q)
    assert (plain.pick_uv, plain.place_uv, plain.theta_index) == (filtered.pick_uv, filtered.place_uv,
                                                                  filtered.theta_index)
    np.testing.assert_allclose(filtered.q_pick, plain.q_pick, atol=1e-3)
