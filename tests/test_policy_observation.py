"""qdp_policy.core.observation: the policy's view of a camera image, rotations, the pick correction.

`render_scene` is a ray-cast stand-in for the simulator's renderer (a raised cloth rectangle on the table),
so that a 1280 x 720 image and the 128 px policy camera can be compared pixel by pixel; the policy tests
in test_policy_checkpoint.py reuse it.
"""

from __future__ import annotations

import numpy as np
import pytest

from qdp_common.core.camera import Camera, CameraConfig, top_down_pose
from qdp_common.workspace import Workspace
from qdp_perception.core.cloth_view import Observation, cloth_mask_from_depth, policy_view, to_gray, workspace_mask
from qdp_policy.core.observation import (
    angles_deg,
    correct_pick,
    pick_point_m,
    place_point_m,
    rotate,
    rotate_image,
    rotate_pixel,
    unrotate_pixel,
    wrap_deg,
)

WORKSPACE = Workspace()
CAMERA = CameraConfig()
CLOTH_X_M = (0.42, 0.62)
CLOTH_Y_M = (-0.12, 0.08)
CLOTH_TOP_M = 0.01
TABLE_RGB = (90, 90, 90)
CLOTH_RGB = (200, 60, 40)


def render_scene(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) uint8 RGB and (H, W) float32 depth [m] of a cloth box CLOTH_TOP_M high on the table."""
    k = camera.intrinsics
    u, v = np.meshgrid(np.arange(k.width_px) + 0.5, np.arange(k.height_px) + 0.5)
    top = camera.pixel_to_plane(np.stack([u, v], axis=-1), CLOTH_TOP_M)
    cloth = ((top[..., 0] >= CLOTH_X_M[0]) & (top[..., 0] <= CLOTH_X_M[1])
             & (top[..., 1] >= CLOTH_Y_M[0]) & (top[..., 1] <= CLOTH_Y_M[1]))
    height = camera.T_world_cam[2, 3]
    depth = np.where(cloth, height - CLOTH_TOP_M, height).astype(np.float32)
    rgb = np.where(cloth[..., None], np.array(CLOTH_RGB, np.uint8), np.array(TABLE_RGB, np.uint8))
    return rgb.astype(np.uint8), depth


def scene_observation(side_px: int = 128) -> tuple[Observation, np.ndarray, np.ndarray, Camera]:
    """The policy's `side_px` view of the full-resolution scene, with the full image and its camera."""
    full = CAMERA.camera()
    rgb, depth = render_scene(full)
    return policy_view(rgb, depth, full, side_px, WORKSPACE), rgb, depth, full


@pytest.fixture(scope="module")
def kinect_obs() -> Observation:
    return scene_observation()[0]


# --- policy_view -------------------------------------------------------------------------------------------
def test_kinect_image_gives_the_policy_cameras_view(kinect_obs: Observation) -> None:
    direct_cam = CAMERA.policy_camera()
    rgb, depth = render_scene(direct_cam)
    direct = policy_view(rgb, depth, direct_cam, CAMERA.policy_side_px, WORKSPACE)
    assert kinect_obs.camera.intrinsics == direct_cam.intrinsics == direct.camera.intrinsics
    np.testing.assert_array_equal(kinect_obs.camera.T_world_cam, direct_cam.T_world_cam)
    assert kinect_obs.gray.shape == kinect_obs.depth_m.shape == (128, 128)
    assert kinect_obs.gray.dtype == np.float32 and kinect_obs.cloth_mask.dtype == bool
    np.testing.assert_array_equal(kinect_obs.workspace_mask, direct.workspace_mask)
    assert direct.cloth_mask.sum() > 300, "the cloth must be seen"
    # The depth is resized with the same pixel centres as the gray image: the cloth mask must not shift.
    mismatched = int((kinect_obs.cloth_mask ^ direct.cloth_mask).sum())
    assert mismatched <= 0.02 * direct.cloth_mask.sum(), f"{mismatched} cloth-mask pixels differ"
    assert np.abs(kinect_obs.gray - direct.gray).mean() < 0.005
    np.testing.assert_allclose(kinect_obs.depth_m[direct.cloth_mask].mean(), direct.depth_m[direct.cloth_mask].mean(),
                               atol=1e-4)


def test_policy_view_rejects_an_image_that_is_not_the_cameras() -> None:
    full = CAMERA.camera()
    with pytest.raises(ValueError, match="720 x 1280"):
        policy_view(np.zeros((480, 640, 3), np.uint8), np.ones((480, 640), np.float32), full, 128, WORKSPACE)


def test_workspace_mask_pixels_see_table_points_inside_the_workspace(kinect_obs: Observation) -> None:
    mask, cam = kinect_obs.workspace_mask, kinect_obs.camera
    v, u = np.nonzero(np.ones_like(mask))
    points = cam.pixel_to_plane(np.stack([u + 0.5, v + 0.5], axis=-1), 0.0)
    inside = np.array([WORKSPACE.contains(p) for p in points])
    np.testing.assert_array_equal(inside, mask[v, u])
    assert 0.1 < mask.mean() < 0.9
    # Independently: the mask's bounding box is the projection of the workspace's corners.
    corners = np.array([[x, y, 0.0] for x in (WORKSPACE.x_min_m, WORKSPACE.x_max_m)
                        for y in (-WORKSPACE.y_abs_max_m, WORKSPACE.y_abs_max_m)])
    uv, _ = cam.world_to_pixel(corners)
    rows, cols = np.nonzero(mask)
    assert abs(cols.min() - uv[:, 0].min()) <= 1 and abs(cols.max() + 1 - uv[:, 0].max()) <= 1
    assert abs(rows.min() - uv[:, 1].min()) <= 1 and abs(rows.max() + 1 - uv[:, 1].max()) <= 1


def test_pick_and_place_points_project_back_onto_their_pixel(kinect_obs: Observation) -> None:
    rows, cols = np.nonzero(kinect_obs.pick_mask())
    for i in (0, len(rows) // 2, len(rows) - 1):
        uv = (int(cols[i]), int(rows[i]))
        pick = pick_point_m(kinect_obs, uv)
        assert pick[2] == pytest.approx(CLOTH_TOP_M, abs=1e-6)
        pixel, depth = kinect_obs.camera.world_to_pixel(pick)
        np.testing.assert_allclose(pixel, np.array(uv) + 0.5, atol=1e-6)
        assert depth == pytest.approx(kinect_obs.depth_m[uv[1], uv[0]], abs=1e-6)
        place = place_point_m(kinect_obs, uv)
        assert place[2] == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(kinect_obs.camera.world_to_pixel(place)[0], np.array(uv) + 0.5, atol=1e-6)


def test_pick_without_a_depth_reading_falls_back_to_the_table() -> None:
    obs = scene_observation(64)[0]
    depth = obs.depth_m.copy()
    depth[10, 20] = np.nan
    blind = Observation(obs.gray, depth, obs.cloth_mask, obs.workspace_mask, obs.camera)
    np.testing.assert_allclose(pick_point_m(blind, (20, 10)), place_point_m(blind, (20, 10)), atol=1e-12)


def test_cloth_mask_needs_the_surface_above_the_table() -> None:
    cam = CAMERA.policy_camera()
    table = cam.T_world_cam[2, 3]
    depth = np.full((128, 128), table, np.float32)
    depth[0, :3] = (table - 0.002, table - 0.001, np.nan)  # 2 mm: cloth; 1 mm: table noise; no reading
    mask = cloth_mask_from_depth(depth, cam)
    assert mask.sum() == 1 and mask[0, 0]


def test_to_gray() -> None:
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[0, 0] = 255
    gray = to_gray(rgb)
    assert gray.dtype == np.float32 and gray[0, 0] == pytest.approx(1.0) and gray[1, 1] == 0.0
    with pytest.raises(ValueError, match="uint8 RGB"):
        to_gray(rgb.astype(np.float32))


# --- rotations ---------------------------------------------------------------------------------------------
D_PX = 32
PIXELS = [(5, 9), (20, 13), (16, 16), (10, 25), (27, 4)]


def brightest(image: np.ndarray) -> tuple[int, int]:
    v, u = np.unravel_index(int(np.argmax(image)), image.shape)
    return int(u), int(v)


@pytest.mark.parametrize("angle", [90.0, 180.0, 270.0, -90.0])
def test_right_angle_rotation_moves_a_pixel_exactly_and_back(angle: float) -> None:
    for uv in PIXELS:
        image = np.zeros((D_PX, D_PX), np.float32)
        image[uv[1], uv[0]] = 1.0
        rotated = rotate_image(image, angle)
        assert rotated.max() == pytest.approx(1.0), "a right angle moves pixels without interpolation"
        seen = brightest(rotated)
        assert seen == rotate_pixel(uv, D_PX, angle)
        assert unrotate_pixel(seen, D_PX, angle) == uv
        mask = np.zeros((D_PX, D_PX), bool)
        mask[uv[1], uv[0]] = True
        assert brightest(rotate_image(mask, angle, nearest=True)) == seen, "masks turn with the image"


def test_rotation_is_counter_clockwise_on_screen() -> None:
    image = np.zeros((D_PX, D_PX), np.float32)
    image[16, 2] = 1.0  # left of the centre
    v, _ = np.unravel_index(int(np.argmax(rotate_image(image, 90.0))), image.shape)
    assert v > D_PX - 5, "left goes to the bottom under a counter-clockwise turn (v points down)"


@pytest.mark.parametrize("angle", [37.0, 15.0, -61.0, 123.4, 345.0])
def test_rotation_by_any_angle_is_undone_within_a_pixel(angle: float) -> None:
    for uv in PIXELS:
        image = np.zeros((D_PX, D_PX), np.float32)
        image[uv[1], uv[0]] = 1.0
        seen = brightest(rotate_image(image, angle))
        expected = rotate_pixel(uv, D_PX, angle)
        assert max(abs(seen[0] - expected[0]), abs(seen[1] - expected[1])) <= 1
        mask = np.zeros((D_PX, D_PX), bool)
        mask[uv[1], uv[0]] = True
        mask_seen = np.argwhere(rotate_image(mask, angle, nearest=True))  # (row, column) of each True pixel
        assert len(mask_seen) <= 2 and all(max(abs(c - seen[0]), abs(r - seen[1])) <= 1 for r, c in mask_seen)
        back = unrotate_pixel(seen, D_PX, angle)
        assert max(abs(back[0] - uv[0]), abs(back[1] - uv[1])) <= 1, (angle, uv, seen, back)


def test_rotate_and_unrotate_pixel_are_inverses() -> None:
    every = [(u, v) for u in range(D_PX) for v in range(D_PX)]
    for angle in (90.0, 180.0, 270.0):
        assert all(unrotate_pixel(rotate_pixel(uv, D_PX, angle), D_PX, angle) == uv for uv in every)
    centre = [(u, v) for u, v in every if (u - 15.5) ** 2 + (v - 15.5) ** 2 < 14**2]  # stays inside the image
    for angle in (37.0, 15.0, 200.0):
        for uv in centre:
            back = unrotate_pixel(rotate_pixel(uv, D_PX, angle), D_PX, angle)
            assert max(abs(back[0] - uv[0]), abs(back[1] - uv[1])) <= 1, (angle, uv, back)
    assert unrotate_pixel((3, 4), D_PX, 0.0) == (3, 4) == rotate_pixel((3, 4), D_PX, 0.0)


def test_rotated_observation_shows_table_in_its_new_corners() -> None:
    obs = scene_observation(64)[0]
    view = rotate(obs, 45.0)
    assert view.gray[0, 0] == pytest.approx(obs.gray[0, 0], abs=1e-6), "no black corners for the network"
    assert view.pick_mask.dtype == bool and view.workspace_mask.dtype == bool
    assert abs(int(view.pick_mask.sum()) - int(obs.pick_mask().sum())) <= 0.1 * obs.pick_mask().sum()
    same = rotate(obs, 0.0)
    assert same.gray is obs.gray and same.angle_deg == 0.0
    np.testing.assert_array_equal(same.pick_mask, obs.pick_mask())


def test_rotation_angles_and_wrapping() -> None:
    assert angles_deg(13) == tuple(float(a) for a in range(0, 181, 15))
    assert angles_deg(1) == (0.0,)
    with pytest.raises(ValueError, match="rotation count 0"):
        angles_deg(0)
    assert wrap_deg(-30.0) == pytest.approx(330.0)
    assert wrap_deg(725.0) == pytest.approx(5.0)
    assert wrap_deg(360.0) == 0.0


# --- the depth correction of the pick ----------------------------------------------------------------------
@pytest.fixture
def blob() -> np.ndarray:
    mask = np.zeros((40, 40), bool)
    mask[10:15, 20:25] = True  # rows 10-14, columns 20-24
    return mask


def test_pick_on_the_cloth_is_kept(blob: np.ndarray) -> None:
    assert correct_pick((22, 12), blob, 10) == (22, 12)


def test_pick_next_to_the_cloth_moves_to_the_nearest_cloth_pixel(blob: np.ndarray) -> None:
    assert correct_pick((30, 12), blob, 10) == (24, 12)  # 6 px right of the blob's right edge
    assert correct_pick((22, 24), blob, 10) == (22, 14)  # exactly 10 px below: still corrected
    assert correct_pick((14, 6), blob, 10) == (20, 10)  # diagonal: 6 and 4 px, about 7.2 px


def test_pick_far_from_the_cloth_is_not_corrected(blob: np.ndarray) -> None:
    assert correct_pick((35, 12), blob, 10) is None  # 11 px away
    assert correct_pick((22, 30), blob, 10) is None
    assert correct_pick((0, 0), np.zeros((40, 40), bool), 10) is None


def test_workspace_mask_of_a_camera_that_misses_the_workspace_is_empty() -> None:
    far = Camera(CAMERA.intrinsics(), top_down_pose((2.0, 2.0), 1.0))
    cam = far.with_intrinsics(far.intrinsics.centre_square(32))
    assert not workspace_mask(cam, WORKSPACE).any()
