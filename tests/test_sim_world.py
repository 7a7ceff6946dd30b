"""qdp_franka_sim.core.world / gripper / crumple: the cloth world as a user sees it.

Physics is kept short: a 12^2 cloth grid where a test does not depend on resolution, and a 640 x 360
half-resolution camera (same field of view as the Kinect) except where the full camera is the point.
"""

from __future__ import annotations

from collections.abc import Iterator

import cv2
import numpy as np
import pytest

from qdp_common.core.camera import Camera, CameraCalibration, CameraConfig, top_down_pose
from qdp_common.core.coverage import coverage_from_mask
from qdp_common.workspace import Workspace
from qdp_franka_sim.core.config import ClothParams, CrumpleConfig, PhysicsConfig, SimConfig
from qdp_franka_sim.core.crumple import crumple
from qdp_franka_sim.core.gripper import FastGripper
from qdp_franka_sim.core.world import TABLE_CENTRE_XY_M, TABLE_HALF_EXTENTS_M, ClothExplodedError, ClothWorld

CENTRE_XY_M = Workspace().centre_xy_m
CLOTH = ClothParams(width_m=0.5, length_m=0.5, mass_kg=0.2, stretch_stiffness=30.0, bend_stiffness=5.0,
                    damping=0.03, friction=0.8)
FAST = SimConfig(physics=PhysicsConfig(grid_per_edge=12))
FULL_CAMERA = CameraConfig().camera()
POLICY_CAMERA = CameraConfig().policy_camera()
HALF_CAMERA = CameraCalibration().scaled(0.5).camera()


@pytest.fixture
def world() -> Iterator[ClothWorld]:
    with ClothWorld(FAST) as w:
        w.reset(CLOTH)
        yield w


def mask_coverage(world: ClothWorld, camera: Camera) -> float:
    result = world.render(camera)
    assert world.cloth_params is not None
    return coverage_from_mask(result.cloth_mask, result.depth_m, camera, world.cloth_params.flat_area_m2)


def projected_mask(camera: Camera, vertices_m: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(H, W) bool: the mesh's triangles projected with world_to_pixel and filled (both windings)."""
    uv, _ = camera.world_to_pixel(vertices_m)
    k = camera.intrinsics
    canvas = np.zeros((k.height_px, k.width_px), np.uint8)
    scaled = np.round((uv - 0.5) * 16).astype(np.int32)
    for tri in faces:
        cv2.fillConvexPoly(canvas, scaled[tri], 1, lineType=cv2.LINE_8, shift=4)
    return canvas > 0


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max(1, (a | b).sum()))


def crumpled(seed: int, config: SimConfig = FAST) -> ClothWorld:
    """A fresh world with the cloth crumpled by default_rng(seed); the caller closes it."""
    world = ClothWorld(config)
    world.reset(CLOTH)
    gripper = FastGripper(world, np.array([*CENTRE_XY_M, 0.3]))
    crumple(world, gripper, np.random.default_rng(seed))
    return world


# --- a flat cloth ------------------------------------------------------------------------------------------
def test_reset_lays_the_cloth_flat_at_the_workspace_centre(world: ClothWorld) -> None:
    v = world.vertices()
    assert v.shape == (144, 3)
    np.testing.assert_allclose(v[:, :2].min(axis=0), [CENTRE_XY_M[0] - 0.25, CENTRE_XY_M[1] - 0.25], atol=1e-3)
    np.testing.assert_allclose(v[:, :2].max(axis=0), [CENTRE_XY_M[0] + 0.25, CENTRE_XY_M[1] + 0.25], atol=1e-3)
    margin = FAST.physics.collision_margin_m
    assert np.all(np.abs(v[:, 2] - margin) < 1e-3)  # resting on the table at the collision margin
    # Vertex id = row * N + col, rows along y, columns along x.
    assert world.grid is not None
    corner = v[world.grid.vertex_id(0, 11)]
    np.testing.assert_allclose(corner[:2], [CENTRE_XY_M[0] + 0.25, CENTRE_XY_M[1] - 0.25], atol=1e-3)


def test_flat_cloth_coverage_from_mesh_and_full_camera_agree() -> None:
    with ClothWorld(SimConfig()) as world:  # the default grid: what training sees
        world.reset(CLOTH)
        vertex = world.coverage()
        assert vertex == pytest.approx(1.0, abs=0.01)
        assert mask_coverage(world, FULL_CAMERA) == pytest.approx(vertex, abs=0.01)


def test_render_shows_the_cloth_where_the_camera_model_projects_it(world: ClothWorld) -> None:
    # An off-centre camera: a mirrored or shifted image would not overlap the projection.
    camera = Camera(CameraCalibration().scaled(0.5).intrinsics(), top_down_pose((0.65, 0.12), 1.0))
    result = world.render(camera)
    expected = projected_mask(camera, world.vertices(), world.faces)
    assert result.rgb.shape == (360, 640, 3) and result.rgb.dtype == np.uint8
    assert result.depth_m.shape == (360, 640) and result.cloth_mask.dtype == bool
    assert expected.sum() > 10_000
    assert iou(result.cloth_mask, expected) > 0.97
    cloth_depth = result.depth_m[result.cloth_mask]
    table_depth = result.depth_m[~result.cloth_mask & (result.depth_m < 1.5)]
    np.testing.assert_allclose(np.median(cloth_depth), 1.0 - FAST.physics.collision_margin_m, atol=1e-3)
    np.testing.assert_allclose(np.median(table_depth), 1.0, atol=1e-3)
    # The cloth's colour, not the table's, inside the mask: blue dominates.
    rgb = result.rgb[result.cloth_mask].astype(float).mean(axis=0)
    assert rgb[2] > rgb[1] > rgb[0]


def test_policy_camera_sees_the_flat_cloth(world: ClothWorld) -> None:
    # 128 px: 5.6 mm per pixel on the table; the flat cloth's edges lie close to pixel boundaries.
    assert mask_coverage(world, POLICY_CAMERA) == pytest.approx(world.coverage(), abs=0.02)


@pytest.mark.parametrize("camera", [POLICY_CAMERA, HALF_CAMERA], ids=["policy", "half"])
def test_render_is_registered_with_the_camera_model_to_a_fraction_of_a_pixel(world: ClothWorld,
                                                                             camera: Camera) -> None:
    # A smaller, rotated cloth off the image centre: the centre of its mask (pixel centres at i + 0.5) must
    # be where world_to_pixel puts the cloth's centre (a planar, fronto-parallel patch keeps its centroid).
    v = world.vertices()
    c, s = np.cos(0.4), np.sin(0.4)
    rotated = (v - v.mean(axis=0)) * [0.6, 0.6, 1.0] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    world.set_vertices(rotated + [0.55, 0.07, FAST.physics.collision_margin_m])
    world.step(1)
    rows, cols = np.nonzero(world.render(camera).cloth_mask)
    centroid = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
    expected, _ = camera.world_to_pixel(world.vertices().mean(axis=0))
    np.testing.assert_allclose(centroid, expected, atol=0.15)


def test_flat_cloth_at_rest_stays_flat(world: ClothWorld) -> None:
    before = world.coverage()
    world.run_for(1.0)
    dt = FAST.physics.time_step_s
    assert world.time_s == pytest.approx((1 + round(1.0 / dt)) * dt)  # reset steps once
    assert world.coverage() == pytest.approx(before, abs=0.01)
    v = world.vertices()
    assert np.all((v[:, 2] > 0.0) & (v[:, 2] < 0.01))


def test_cloth_lying_upside_down_is_visible(world: ClothWorld) -> None:
    v = world.vertices()
    flipped = v.copy()
    flipped[:, 1] = 2 * CENTRE_XY_M[1] - v[:, 1]  # mirror in y: same footprint, every triangle faces down
    world.set_vertices(flipped)
    world.step(1)
    assert world.coverage() == pytest.approx(1.0, abs=0.01)
    assert mask_coverage(world, HALF_CAMERA) == pytest.approx(world.coverage(), abs=0.02)


# --- crumpling ------------------------------------------------------------------------------------------
def test_same_seed_same_crumple_different_seed_different() -> None:
    quick = SimConfig(physics=FAST.physics, crumple=CrumpleConfig(repetitions=(1, 1), settle_s=0.3))
    worlds = [crumpled(seed, quick) for seed in (3, 3, 4)]
    try:
        a, b, c = (w.vertices() for w in worlds)
        np.testing.assert_array_equal(a, b)
        assert np.abs(a - c).max() > 0.05
    finally:
        for w in worlds:
            w.close()


@pytest.fixture(scope="module")
def crumpled_world() -> Iterator[ClothWorld]:
    world = crumpled(seed=0)
    yield world
    world.close()


def test_crumpled_cloth_covers_less_and_stays_in_view(crumpled_world: ClothWorld) -> None:
    v = crumpled_world.vertices()
    assert crumpled_world.coverage() < 0.9
    assert np.all(v[:, 2] > -0.005)  # nothing fell through the table
    assert np.all(v[:, 2] < 0.3)  # it lies on the table, not hanging
    ws = Workspace()
    centre = v[:, :2].mean(axis=0)
    assert ws.x_min_m - 0.1 <= centre[0] <= ws.x_max_m + 0.1 and abs(centre[1]) <= ws.y_abs_max_m


def test_crumpled_cloth_is_all_in_the_rendered_mask(crumpled_world: ClothWorld) -> None:
    result = crumpled_world.render(HALF_CAMERA)
    expected = projected_mask(HALF_CAMERA, crumpled_world.vertices(), crumpled_world.faces)
    missing = (expected & ~result.cloth_mask).sum() / expected.sum()
    assert missing < 0.05, f"{missing:.0%} of the cloth's projected area is missing from the mask"


def test_crumpled_mask_and_vertex_coverage_agree(crumpled_world: ClothWorld) -> None:
    assert mask_coverage(crumpled_world, HALF_CAMERA) == pytest.approx(crumpled_world.coverage(), abs=0.03)


def assert_crumpled_in_reach(world: ClothWorld) -> None:
    v = world.vertices()
    ws = Workspace()
    assert world.coverage() < 0.9
    assert v[:, 2].min() > -0.005 and v[:, 2].max() < 0.3
    centre = v[:, :2].mean(axis=0)
    assert ws.x_min_m - 0.1 <= centre[0] <= ws.x_max_m + 0.1 and abs(centre[1]) <= ws.y_abs_max_m


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
def test_default_config_crumples_sampled_cloths_in_reach(seed: int) -> None:
    # The production simulator: default grid and time step, a cloth from the default ranges.
    config = SimConfig()
    rng = np.random.default_rng(seed)
    with ClothWorld(config) as world:
        world.reset(config.cloth.sample(rng))
        crumple(world, FastGripper(world, np.array([*CENTRE_XY_M, 0.3])), rng)
        assert_crumpled_in_reach(world)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(3))
def test_the_largest_lightest_cloth_stays_on_the_table_or_ends_the_episode(seed: int) -> None:
    # The corner of the default ranges the stability check is sized for: 0.65 m, 40 N/m, 0.1 kg (k dt^2/m = 0.92).
    # Laid down from 1 m, such a cloth can collapse out of reach; it must never fall off silently.
    cloth = ClothParams(width_m=0.65, length_m=0.65, mass_kg=0.1, stretch_stiffness=40.0, bend_stiffness=0.3,
                        damping=0.01, friction=0.8)
    with ClothWorld(SimConfig()) as world:
        world.reset(cloth)
        try:
            crumple(world, FastGripper(world, np.array([*CENTRE_XY_M, 0.3])), np.random.default_rng(seed))
        except ClothExplodedError as exc:
            assert "table" in str(exc)
            return
        v = world.vertices()
        assert v[:, 2].min() > -0.005 and v[:, 2].max() < 0.3


def cloth_past_the_table_edge(world: ClothWorld) -> None:
    """Move the flat cloth so that it lies just beyond the table's far edge (x), at table height."""
    hx, _, _ = TABLE_HALF_EXTENTS_M
    v = world.vertices()
    v[:, 0] += TABLE_CENTRE_XY_M[0] + hx + 0.05 - v[:, 0].min()
    world.set_vertices(v)


def test_cloth_falling_off_the_table_ends_the_episode(world: ClothWorld) -> None:
    cloth_past_the_table_edge(world)
    with pytest.raises(ClothExplodedError):
        world.run_for(2.0)
    assert world.time_s < 1.0


def test_cloth_falling_off_the_table_is_reported_as_such(world: ClothWorld) -> None:
    cloth_past_the_table_edge(world)
    with pytest.raises(ClothExplodedError, match="table") as info:
        world.run_for(2.0)
    assert "exploded" not in str(info.value)
    assert world.time_s < 0.2  # noticed when it leaves the table top, not after falling 2 m


def test_world_before_reset_and_after_close() -> None:
    world = ClothWorld(FAST)
    with pytest.raises(RuntimeError, match="call reset"):
        _ = world.faces
    world.close()
    world.close()  # closing twice is harmless
