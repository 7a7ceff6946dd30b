"""qdp_common.core.camera.LensDistortion: the sim's camera distorts its pinhole render with the calibration's
rational_polynomial lens, policy_node undoes it with camera_info's K and D; zero coefficients are the identity."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from qdp_common.core.camera import CameraCalibration, LensDistortion, load_camera_calibration

SMALL = 0.25
"""Tests run on the calibration at a quarter of its resolution (320 x 180): the same lens, maps 16x cheaper."""


@pytest.fixture(scope="module")
def lens() -> LensDistortion:
    return load_camera_calibration().scaled(SMALL).lens()


def pixel_grid(lens: LensDistortion) -> tuple[np.ndarray, np.ndarray]:
    k = lens.intrinsics
    return np.meshgrid(np.arange(k.width_px, dtype=np.float32), np.arange(k.height_px, dtype=np.float32))


def test_zero_coefficients_are_exactly_the_identity_both_ways() -> None:
    lens = CameraCalibration().scaled(SMALL).lens()
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (180, 320, 3), dtype=np.uint8)
    depth = rng.uniform(0.9, 1.1, (180, 320)).astype(np.float32)
    depth[5:9, 7:20] = np.nan  # no reading stays no reading
    assert lens.is_pinhole and lens.margin_px == 0
    for image, nearest in ((rgb, False), (depth, True)):
        for out in (lens.distort(image, nearest), lens.undistort(image, nearest)):
            assert out.dtype == image.dtype
            np.testing.assert_array_equal(out, image)


def test_the_lens_moves_each_point_where_opencvs_rational_model_puts_it(lens: LensDistortion) -> None:
    """A dot rendered at a pinhole pixel shows in the distorted image where cv2.projectPoints (the model a real
    driver's D means) projects it."""
    k = lens.intrinsics
    K = np.array([[k.fx_px, 0, k.cx_px - 0.5], [0, k.fy_px, k.cy_px - 0.5], [0, 0, 1.0]])  # OpenCV's pixel centres
    for u, v in ((40, 30), (160, 90), (290, 160), (300, 20)):
        ray = np.array([[(u - K[0, 2]) / k.fx_px, (v - K[1, 2]) / k.fy_px, 1.0]])
        seen, _ = cv2.projectPoints(ray, np.zeros(3), np.zeros(3), K, np.asarray(lens.coefficients))
        pinhole = np.zeros((180 + 2 * lens.margin_px, 320 + 2 * lens.margin_px), np.float32)
        pinhole[v + lens.margin_px, u + lens.margin_px] = 1.0
        blob = cv2.GaussianBlur(pinhole, (0, 0), 2.0)
        shown = lens.distort(blob)
        row, col = np.unravel_index(np.nanargmax(shown), shown.shape)
        assert np.hypot(col - seen[0, 0, 0], row - seen[0, 0, 1]) <= 1.0, (u, v, (col, row), seen)


def test_the_lens_bends_the_image_as_a_kinect_does(lens: LensDistortion) -> None:
    x, y = pixel_grid(lens)
    ux, uy = lens.undistort_map
    shift = np.hypot(ux - x, uy - y) / SMALL  # in full-resolution pixels
    assert shift[90, 160] < 0.05  # nothing at the principal point
    assert 5.0 < shift[0, 160] < 15.0 and 20.0 < shift[0, 0] < 50.0  # the edges and corners move


def test_undistorting_the_distorted_image_gives_each_pixel_back(lens: LensDistortion) -> None:
    """Round trip of pixel positions: pinhole pixel -> where the lens shows it -> back through the sim's map."""
    x, y = pixel_grid(lens)
    ux, uy = lens.undistort_map
    sx, sy = (m + lens.margin_px for m in lens.source_map)
    back_x = cv2.remap(sx, ux, uy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) - lens.margin_px
    back_y = cv2.remap(sy, ux, uy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) - lens.margin_px
    seen = (ux >= 0) & (ux <= 319) & (uy >= 0) & (uy <= 179)
    error = np.hypot(back_x - x, back_y - y)[seen]
    assert seen.mean() > 0.85
    assert error.max() < 0.01


def test_an_image_survives_the_round_trip_where_the_lens_sees_it(lens: LensDistortion) -> None:
    x, y = pixel_grid(lens)
    m = lens.margin_px
    px, py = np.meshgrid(np.arange(320 + 2 * m) - m, np.arange(180 + 2 * m) - m)
    smooth = (127 + 100 * np.sin(px / 9.0) * np.cos(py / 7.0)).astype(np.uint8)
    rgb = np.dstack([smooth, smooth[::-1, ::-1], np.full_like(smooth, 80)])
    depth = (1.0 - 0.1 * ((px // 20 + py // 20) % 2)).astype(np.float32)  # a chequer of two heights
    back_rgb = lens.undistort(lens.distort(rgb))
    back_depth = lens.undistort(lens.distort(depth, nearest=True), nearest=True)
    inner = (slice(20, 160), slice(40, 280))
    diff = np.abs(back_rgb.astype(int) - rgb[m:m + 180, m:m + 320])[inner]
    assert diff.mean() < 3.0
    same = back_depth[inner] == depth[m:m + 180, m:m + 320][inner]
    assert same.mean() > 0.97  # nearest sampling: only pixels on a chequer edge may move by one


def test_the_lens_does_not_see_the_pinhole_corners_and_says_so_with_no_reading(lens: LensDistortion) -> None:
    depth = np.ones((180 + 2 * lens.margin_px, 320 + 2 * lens.margin_px), np.float32)
    back = lens.undistort(lens.distort(depth, nearest=True), nearest=True)
    assert np.isnan(back[0, 0]) and np.isnan(back[-1, -1])  # outside the lens's view: no reading, not a depth
    assert back[90, 160] == 1.0


def test_a_wrong_image_size_or_coefficient_count_is_refused(lens: LensDistortion) -> None:
    with pytest.raises(ValueError, match=r"does not match the camera's 180 x 320"):
        lens.undistort(np.zeros((720, 1280), np.float32))
    with pytest.raises(ValueError, match="the rational model has 8"):
        LensDistortion(lens.intrinsics, (0.1, 0.0, 0.0, 0.0, 0.0))
