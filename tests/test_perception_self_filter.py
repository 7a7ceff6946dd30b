"""The robot self-filter (qdp_perception.core.self_filter) and mask_robot: the arm out of the policy's view.

The Panda stands in the top-down camera's view even at its ready posture; its depth stands above the table, so
the depth-based cloth mask took it for cloth and the policy, trained without an arm in view, chose other moves.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from qdp_franka_sim.core.config import PhysicsConfig, SimConfig
from qdp_franka_sim.core.panda import HOME_Q
from qdp_franka_sim.core.world import ClothWorld, render_tiny
from qdp_perception.core.self_filter import RobotSelfFilter
from qdp_policy.core.observation import mask_robot, policy_view

FAST = SimConfig(physics=PhysicsConfig(grid_per_edge=6, time_step_s=0.0025))
ARM = dataclasses.replace(FAST, with_arm=True, physics=PhysicsConfig(grid_per_edge=6, time_step_s=0.001))


@pytest.fixture(scope="module")
def self_filter():
    with RobotSelfFilter(margin_px=0) as f:
        yield f


def _arm_world_seg(q: tuple[float, ...]) -> tuple[np.ndarray, ClothWorld]:
    world = ClothWorld(ARM)
    world.reset(FAST.cloth.sample(np.random.default_rng(0)))
    world.panda.reset(q)
    camera = ARM.camera.policy_camera(ARM.workspace.centre_xy_m)
    return render_tiny(world.client, camera)[2] == world.panda.body, world


def test_the_filter_finds_exactly_the_pixels_that_see_the_arm(self_filter: RobotSelfFilter) -> None:
    camera = ARM.camera.policy_camera(ARM.workspace.centre_xy_m)
    for q in (HOME_Q, (0.4, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785)):
        truth, world = _arm_world_seg(q)
        world.close()
        mask = self_filter.mask(np.array(q), camera)
        assert mask.shape == (camera.intrinsics.height_px, camera.intrinsics.width_px)
        assert truth.sum() > 100  # the arm is in view, even at the ready posture
        # the model-only render finds the same pixels, except where the cloth or table stood in front of the arm
        assert (mask & truth).sum() == truth.sum() and (mask & ~truth).sum() <= 0.02 * truth.sum()
    other = self_filter.mask(np.array((0.4, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785)), camera)
    assert (other != self_filter.mask(np.array(HOME_Q), camera)).sum() > 50  # the mask follows the joints


def test_the_margin_grows_the_mask_and_bad_input_is_named() -> None:
    camera = ARM.camera.policy_camera(ARM.workspace.centre_xy_m)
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
    camera = FAST.camera.policy_camera(FAST.workspace.centre_xy_m)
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
    camera = FAST.camera.camera(FAST.workspace.centre_xy_m)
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
