"""qdp_common.core.camera: pixel <-> world conversions, crops and the OpenGL matrices, by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qdp_common.core.camera import Camera, CameraCalibration, CameraConfig, CameraIntrinsics, top_down_pose
from qdp_common.workspace import Workspace

CENTRE_XY_M = Workspace().centre_xy_m  # (0.51, 0.0)
HEIGHT_M = CameraCalibration().T_base_camera.xyz_m[2]  # 1.0
FX_PX = CameraCalibration().fx_px  # 605.0


@pytest.fixture(scope="module")
def kinect() -> Camera:
    return CameraConfig().camera()


@pytest.fixture(scope="module")
def policy() -> Camera:
    return CameraConfig().policy_camera()


def random_pixels(camera: Camera, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    k = camera.intrinsics
    uv = np.stack([rng.uniform(0, k.width_px, n), rng.uniform(0, k.height_px, n)], axis=-1)
    return uv, rng.uniform(0.3, 3.0, n)


# --- round trips ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["kinect", "policy"])
def test_pixel_world_pixel_round_trip(which: str, request: pytest.FixtureRequest) -> None:
    camera: Camera = request.getfixturevalue(which)
    uv, depth = random_pixels(camera, 500, seed=1)
    world = camera.pixel_to_world(uv, depth)
    uv_back, depth_back = camera.world_to_pixel(world)
    np.testing.assert_allclose(uv_back, uv, atol=1e-9)
    np.testing.assert_allclose(depth_back, depth, atol=1e-12)


@pytest.mark.parametrize("which", ["kinect", "policy"])
def test_world_pixel_world_round_trip(which: str, request: pytest.FixtureRequest) -> None:
    camera: Camera = request.getfixturevalue(which)
    rng = np.random.default_rng(2)
    world = np.stack([rng.uniform(0.2, 0.8, 300), rng.uniform(-0.3, 0.3, 300), rng.uniform(0.0, 0.6, 300)], -1)
    uv, depth = camera.world_to_pixel(world)
    np.testing.assert_allclose(depth, HEIGHT_M - world[:, 2], atol=1e-12)  # camera looks straight down
    np.testing.assert_allclose(camera.pixel_to_world(uv, depth), world, atol=1e-12)


def test_batch_shapes_are_kept(kinect: Camera) -> None:
    uv = np.full((4, 5, 2), 100.0)
    world = kinect.pixel_to_world(uv, np.ones((4, 5)))
    assert world.shape == (4, 5, 3)
    pix, depth = kinect.world_to_pixel(world)
    assert pix.shape == (4, 5, 2) and depth.shape == (4, 5)


# --- where the camera looks --------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["kinect", "policy"])
def test_principal_point_is_straight_below(which: str, request: pytest.FixtureRequest) -> None:
    camera: Camera = request.getfixturevalue(which)
    k = camera.intrinsics
    centre = np.array([k.width_px / 2, k.height_px / 2])
    np.testing.assert_allclose(camera.pixel_to_world(centre, HEIGHT_M), [*CENTRE_XY_M, 0.0], atol=1e-12)
    np.testing.assert_allclose(camera.pixel_to_plane(centre, 0.0), [*CENTRE_XY_M, 0.0], atol=1e-12)
    uv, depth = camera.world_to_pixel(np.array([*CENTRE_XY_M, 0.0]))
    np.testing.assert_allclose(uv, centre, atol=1e-9)
    assert depth == pytest.approx(HEIGHT_M)


def test_image_up_is_world_plus_x_and_image_right_is_world_minus_y(kinect: Camera) -> None:
    cu, cv = 640.0, 360.0
    up = kinect.pixel_to_plane(np.array([cu, cv - 121.0]), 0.0)  # 121 px above the centre
    right = kinect.pixel_to_plane(np.array([cu + 121.0, cv]), 0.0)
    # 121 px at f = 605 px and 1 m below the camera: 0.2 m on the table.
    np.testing.assert_allclose(up, [CENTRE_XY_M[0] + 0.2, CENTRE_XY_M[1], 0.0], atol=1e-12)
    np.testing.assert_allclose(right, [CENTRE_XY_M[0], CENTRE_XY_M[1] - 0.2, 0.0], atol=1e-12)


def test_a_point_in_front_of_the_robot_appears_near_the_image_top(kinect: Camera) -> None:
    far, near = kinect.world_to_pixel(np.array([[0.7, 0.0, 0.0], [0.3, 0.0, 0.0]]))[0]
    assert far[1] < 360.0 < near[1]
    left_side, right_side = kinect.world_to_pixel(np.array([[0.5, 0.2, 0.0], [0.5, -0.2, 0.0]]))[0]
    assert left_side[0] < 640.0 < right_side[0]  # robot's left (+y) is image left


@pytest.mark.parametrize("plane_z_m", [0.0, 0.05, 0.3])
def test_pixel_to_plane_hits_the_plane(kinect: Camera, plane_z_m: float) -> None:
    uv, _ = random_pixels(kinect, 200, seed=3)
    hits = kinect.pixel_to_plane(uv, plane_z_m)
    np.testing.assert_allclose(hits[:, 2], plane_z_m, atol=1e-12)
    uv_back, depth = kinect.world_to_pixel(hits)
    np.testing.assert_allclose(uv_back, uv, atol=1e-9)
    np.testing.assert_allclose(depth, HEIGHT_M - plane_z_m, atol=1e-12)


def test_image_corner_on_the_table_by_hand(kinect: Camera) -> None:
    corner = kinect.pixel_to_plane(np.array([0.0, 0.0]), 0.0)  # top-left corner of the image
    # u = 0 is 640 px left of centre -> world +y by 640/605 m; v = 0 is 360 px up -> world +x by 360/605 m.
    np.testing.assert_allclose(corner, [CENTRE_XY_M[0] + 360 / 605, CENTRE_XY_M[1] + 640 / 605, 0.0], atol=1e-12)


def test_pixel_footprint(kinect: Camera) -> None:
    assert kinect.pixel_footprint_m2(np.float64(1.0)) == pytest.approx(1 / 605**2)
    assert kinect.pixel_footprint_m2(np.float64(0.5)) == pytest.approx(0.25 / 605**2)


def test_pixel_index_floors_and_clips(kinect: Camera) -> None:
    idx = kinect.pixel_index(np.array([[0.0, 0.0], [0.99, 719.99], [1279.5, 10.2], [-3.0, 900.0], [2000.0, -0.5]]))
    np.testing.assert_array_equal(idx, [[0, 0], [0, 719], [1279, 10], [0, 719], [1279, 0]])


# --- crops: the policy camera --------------------------------------------------------------------------
def test_crop_resize_by_hand() -> None:
    k = CameraIntrinsics(640, 480, fx_px=500.0, fy_px=400.0, cx_px=320.0, cy_px=240.0)
    crop = k.crop_resize(100, 40, 400, 300, 200, 150)
    assert crop == CameraIntrinsics(200, 150, fx_px=250.0, fy_px=200.0, cx_px=110.0, cy_px=100.0)


def test_centre_square_of_the_kinect_by_hand() -> None:
    k = CameraConfig().intrinsics()
    assert (k.width_px, k.height_px, k.cx_px, k.cy_px) == (1280, 720, 640.0, 360.0)
    sq = k.centre_square(128)
    # The 720 x 720 square starting at u = 280 px, scaled by 128 / 720.
    assert (sq.width_px, sq.height_px) == (128, 128)
    assert sq.fx_px == pytest.approx(605 * 128 / 720) and sq.fy_px == pytest.approx(605 * 128 / 720)
    assert sq.cx_px == pytest.approx(64.0) and sq.cy_px == pytest.approx(64.0)


def test_policy_camera_sees_the_crop_of_the_full_image(kinect: Camera, policy: Camera) -> None:
    assert policy.intrinsics.width_px == policy.intrinsics.height_px == CameraConfig().policy_side_px
    np.testing.assert_array_equal(policy.T_world_cam, kinect.T_world_cam)
    rng = np.random.default_rng(4)
    world = np.stack([rng.uniform(0.2, 0.8, 100), rng.uniform(-0.3, 0.3, 100), rng.uniform(0.0, 0.3, 100)], -1)
    full, _ = kinect.world_to_pixel(world)
    small, _ = policy.world_to_pixel(world)
    np.testing.assert_allclose(small, (full - [280.0, 0.0]) * (128 / 720), atol=1e-9)


def test_policy_camera_field_of_view_on_the_table(policy: Camera) -> None:
    left_top = policy.pixel_to_plane(np.array([0.0, 0.0]), 0.0)
    right_bottom = policy.pixel_to_plane(np.array([128.0, 128.0]), 0.0)
    half_m = 360 / 605  # the square spans 720 px of the Kinect at 1 m
    np.testing.assert_allclose(left_top, [CENTRE_XY_M[0] + half_m, CENTRE_XY_M[1] + half_m, 0.0], atol=1e-12)
    np.testing.assert_allclose(right_bottom, [CENTRE_XY_M[0] - half_m, CENTRE_XY_M[1] - half_m, 0.0], atol=1e-12)


def test_crop_outside_the_image_raises() -> None:
    k = CameraConfig().intrinsics()
    with pytest.raises(ValueError, match="outside the 1280 x 720 image"):
        k.crop_resize(1000, 0, 400, 300, 100, 100)
    with pytest.raises(ValueError, match="outside"):
        k.crop_resize(-1, 0, 100, 100, 100, 100)


# --- OpenGL matrices ---------------------------------------------------------------------------------
def gl_project(camera: Camera, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels and depth-buffer values of world points through the column-major GL view/projection."""
    view = np.array(camera.view_matrix_gl()).reshape(4, 4).T
    proj = np.array(camera.projection_matrix_gl()).reshape(4, 4).T
    homog = np.concatenate([world, np.ones((len(world), 1))], axis=1)
    clip = homog @ (proj @ view).T
    ndc = clip[:, :3] / clip[:, 3:]
    k = camera.intrinsics
    u = (ndc[:, 0] + 1) / 2 * k.width_px
    v = (1 - ndc[:, 1]) / 2 * k.height_px  # GL's y is up, image rows go down
    return np.stack([u, v], -1), (ndc[:, 2] + 1) / 2


@pytest.mark.parametrize("which", ["kinect", "policy", "off_centre"])
def test_gl_matrices_project_like_world_to_pixel(which: str, request: pytest.FixtureRequest) -> None:
    if which == "off_centre":
        k = CameraIntrinsics(320, 240, fx_px=300.0, fy_px=280.0, cx_px=150.0, cy_px=130.0)
        camera = Camera(k, top_down_pose((0.4, 0.1), 0.8), near_m=0.1, far_m=2.0)
    else:
        camera = request.getfixturevalue(which)
    rng = np.random.default_rng(5)
    world = np.stack([rng.uniform(0.3, 0.7, 200), rng.uniform(-0.25, 0.25, 200), rng.uniform(0.0, 0.4, 200)], -1)
    uv_gl, zbuf = gl_project(camera, world)
    uv, depth = camera.world_to_pixel(world)
    np.testing.assert_allclose(uv_gl, uv, atol=1e-6)
    assert np.all((zbuf > 0) & (zbuf < 1))
    np.testing.assert_allclose(camera.depth_from_buffer(zbuf), depth, rtol=1e-5)  # float32 output


def test_gl_view_matrix_is_a_rigid_transform_to_a_y_up_eye(kinect: Camera) -> None:
    view = np.array(kinect.view_matrix_gl()).reshape(4, 4).T
    np.testing.assert_allclose(view[:3, :3] @ view[:3, :3].T, np.eye(3), atol=1e-12)
    # The table point straight below is 1 m in front of the eye (GL looks along -z).
    np.testing.assert_allclose(view @ [*CENTRE_XY_M, 0.0, 1.0], [0.0, 0.0, -1.0, 1.0], atol=1e-12)
    # World +x (image up) is the eye's +y.
    np.testing.assert_allclose(view[:3, :3] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)


def test_depth_buffer_ends_are_the_clip_planes(kinect: Camera) -> None:
    depth = kinect.depth_from_buffer(np.array([0.0, 1.0]))
    np.testing.assert_allclose(depth, [kinect.near_m, kinect.far_m], rtol=1e-6)


# --- validation ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"width_px": 4}, "image size 4 x 720 px must be within 8..8192"),
        ({"height_px": 10000}, "image size 1280 x 10000 px must be within 8..8192"),
        ({"fx_px": 0.0}, "fx_px = 0.0 must be a positive focal length"),
        ({"fy_px": -5.0}, "fy_px = -5.0 must be a positive"),
        ({"fx_px": math.nan}, "fx_px = nan"),
        ({"cx_px": math.inf}, "cx_px = inf is not finite"),
        ({"cy_px": math.nan}, "cy_px = nan is not finite"),
    ],
)
def test_invalid_intrinsics_raise_naming_the_field(kwargs: dict, match: str) -> None:
    args = {"width_px": 1280, "height_px": 720, "fx_px": 605.0, "fy_px": 605.0, "cx_px": 640.0, "cy_px": 360.0}
    with pytest.raises(ValueError, match=match):
        CameraIntrinsics(**{**args, **kwargs})


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"policy_side_px": 8}, r"camera.policy_side_px = 8 must be within \[16, 1024\]"),
        ({"depth_noise_std_m": -0.01}, r"camera.depth_noise_std_m = -0.01 must be within \[0.0, 0.05\]"),
    ],
)
def test_invalid_camera_config_raises_naming_the_field(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CameraConfig(**kwargs)


def test_the_top_down_camera_is_exactly_the_calibrations_default_pose() -> None:
    assert np.array_equal(CameraCalibration().camera().T_world_cam, top_down_pose(CENTRE_XY_M, HEIGHT_M))


def test_invalid_pose_and_clip_planes_raise() -> None:
    k = CameraConfig().intrinsics()
    pose = top_down_pose(CENTRE_XY_M, 1.0)
    mirrored = pose.copy()
    mirrored[:3, 0] *= -1  # a reflection, not a rotation
    with pytest.raises(ValueError, match="not a proper rotation"):
        Camera(k, mirrored)
    with pytest.raises(ValueError, match="finite 4x4"):
        Camera(k, np.eye(3))
    nan_pose = pose.copy()
    nan_pose[0, 3] = math.nan
    with pytest.raises(ValueError, match="finite 4x4"):
        Camera(k, nan_pose)
    with pytest.raises(ValueError, match="0 < near < far"):
        Camera(k, pose, near_m=2.0, far_m=1.0)
    with pytest.raises(ValueError, match="0 < near < far"):
        Camera(k, pose, near_m=0.0)
    with pytest.raises(ValueError, match="camera height 0.05 m must be above 0.1 m"):
        top_down_pose(CENTRE_XY_M, 0.05)
