"""qdp_common.core.coverage: mesh and mask coverage against hand-computed areas."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from qdp_common.core.camera import Camera, CameraConfig
from qdp_common.core.coverage import coverage_from_mask, coverage_from_vertices
from qdp_common.workspace import Workspace
from qdp_franka_sim.core.mesh import ClothGrid

CENTRE_XY_M = Workspace().centre_xy_m


def placed(grid: ClothGrid, xy_m: tuple[float, float] = CENTRE_XY_M, z_m: float = 0.004,
           yaw_rad: float = 0.0) -> np.ndarray:
    """(V, 3) vertices of the flat grid, rotated by `yaw_rad` about z, centred at `xy_m`, at height `z_m`."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    v = grid.vertices @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T
    return v + [xy_m[0], xy_m[1], z_m]


def folded_in_half(grid: ClothGrid, lift_m: float = 0.01) -> np.ndarray:
    """The right half (x > 0) mirrored over the middle column onto the left half, slightly raised."""
    v = grid.vertices.copy()
    right = v[:, 0] > 1e-12
    v[right, 0] *= -1.0
    v[right, 2] += lift_m
    return v


# --- coverage from the mesh ----------------------------------------------------------------------------
@pytest.mark.parametrize(("n", "width_m", "length_m"), [(16, 0.5, 0.5), (12, 0.3, 0.5), (24, 0.65, 0.4)])
def test_flat_grid_covers_its_area(n: int, width_m: float, length_m: float) -> None:
    grid = ClothGrid(n, width_m, length_m)
    assert coverage_from_vertices(placed(grid), grid.faces, width_m * length_m) == pytest.approx(1.0, abs=0.01)


def test_rotated_and_moved_flat_grid_covers_its_area() -> None:
    grid = ClothGrid(16, 0.5, 0.4)
    v = placed(grid, (0.62, -0.13), z_m=0.2, yaw_rad=0.6)
    assert coverage_from_vertices(v, grid.faces, 0.2) == pytest.approx(1.0, abs=0.01)


def test_flat_grid_coverage_scales_with_the_reference_area() -> None:
    grid = ClothGrid(16, 0.5, 0.5)
    assert coverage_from_vertices(placed(grid), grid.faces, 0.5) == pytest.approx(0.5, abs=0.005)


def test_single_triangle_by_hand() -> None:
    tri = np.array([[0.1, 0.2, 0.0], [0.5, 0.2, 0.0], [0.1, 0.6, 0.0]])
    # Area 0.08 m^2 over a reference of 0.16 m^2; at 1 mm the raster's edge pixels add well under 1 %.
    assert coverage_from_vertices(tri, np.array([[0, 1, 2]]), 0.16) == pytest.approx(0.5, abs=0.005)


def test_height_does_not_change_mesh_coverage() -> None:
    grid = ClothGrid(16, 0.5, 0.5)
    low = coverage_from_vertices(placed(grid, z_m=0.0), grid.faces, 0.25)
    high = coverage_from_vertices(placed(grid, z_m=0.4), grid.faces, 0.25)
    assert high == pytest.approx(low, abs=1e-9)


@pytest.mark.parametrize(("n", "expected"), [(17, 0.5), (16, 0.5 - 0.5 / 15 / 2 / 0.5)])
def test_grid_folded_in_half_covers_half(n: int, expected: float) -> None:
    grid = ClothGrid(n, 0.5, 0.5)
    v = folded_in_half(grid)
    # An even grid has no middle column: the middle cell collapses, losing half a cell's width.
    assert coverage_from_vertices(v, grid.faces, 0.25) == pytest.approx(expected, abs=0.01)


def test_two_identical_layers_do_not_cancel() -> None:
    # Regression: one fillPoly over all triangles uses even-odd filling, so exact overlaps would vanish.
    grid = ClothGrid(12, 0.4, 0.4)
    one = placed(grid)
    two = np.concatenate([one, one + [0.0, 0.0, 0.01]])
    faces = np.concatenate([grid.faces, grid.faces + len(one)])
    assert coverage_from_vertices(two, faces, 0.16) == pytest.approx(1.0, abs=0.01)
    triple = np.concatenate([two, one + [0.0, 0.0, 0.02]])
    faces3 = np.concatenate([faces, grid.faces + 2 * len(one)])
    assert coverage_from_vertices(triple, faces3, 0.16) == pytest.approx(1.0, abs=0.01)


def test_half_overlapping_layers_cover_the_union() -> None:
    grid = ClothGrid(12, 0.4, 0.4)
    a = placed(grid)
    b = a + [0.2, 0.0, 0.01]  # shifted by half a width: union = 1.5 cloths
    faces = np.concatenate([grid.faces, grid.faces + len(a)])
    assert coverage_from_vertices(np.concatenate([a, b]), faces, 0.16) == pytest.approx(1.5, abs=0.015)


def test_triangle_orientation_does_not_matter() -> None:
    grid = ClothGrid(12, 0.4, 0.4)
    flipped = grid.faces[:, ::-1]  # clockwise seen from above, as on a cloth lying upside down
    assert coverage_from_vertices(placed(grid), flipped, 0.16) == pytest.approx(1.0, abs=0.01)


def test_crumpled_grid_coverage_is_between_zero_and_one() -> None:
    grid = ClothGrid(16, 0.5, 0.5)
    rng = np.random.default_rng(0)
    v = placed(grid) * [0.6, 0.6, 1.0] + rng.normal(0.0, 0.01, (256, 3))  # squeezed to 0.36 of its area
    c = coverage_from_vertices(v, grid.faces, 0.25)
    assert 0.3 < c < 0.45


# --- coverage from a camera mask -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def kinect() -> Camera:
    return CameraConfig().camera()


def test_mask_coverage_by_hand(kinect: Camera) -> None:
    mask = np.zeros((720, 1280), bool)
    mask[100:150, 200:300] = True  # 5000 px
    depth = np.full((720, 1280), 0.7, np.float32)  # outside the mask: ignored
    depth[100:150, 200:300] = 1.0
    # 5000 px at 1 m: 5000 / 605^2 m^2; over a 0.01 m^2 cloth.
    assert coverage_from_mask(mask, depth, kinect, 0.01) == pytest.approx(5000 / 605**2 / 0.01, rel=1e-6)
    depth[100:150, 200:300] = 0.5  # half the depth: a quarter of the footprint per pixel
    assert coverage_from_mask(mask, depth, kinect, 0.01) == pytest.approx(1250 / 605**2 / 0.01, rel=1e-6)


def test_mask_coverage_ignores_non_finite_depth(kinect: Camera) -> None:
    mask = np.zeros((720, 1280), bool)
    mask[0:10, 0:10] = True
    depth = np.ones((720, 1280), np.float32)
    depth[0:5, 0:10] = np.nan
    assert coverage_from_mask(mask, depth, kinect, 1.0) == pytest.approx(50 / 605**2, rel=1e-6)


def test_empty_mask_is_zero_coverage(kinect: Camera) -> None:
    assert coverage_from_mask(np.zeros((720, 1280), bool), np.ones((720, 1280), np.float32), kinect, 0.25) == 0.0


def rasterised_view(camera: Camera, vertices_m: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mask, depth) of a flat horizontal mesh seen by `camera`, drawn by projecting its triangles."""
    uv, depth = camera.world_to_pixel(vertices_m)
    k = camera.intrinsics
    canvas = np.zeros((k.height_px, k.width_px), np.uint8)
    scaled = np.round((uv - 0.5) * 16).astype(np.int32)  # pixel centres at integer points, 4 subpixel bits
    for tri in faces:
        cv2.fillConvexPoly(canvas, scaled[tri], 1, lineType=cv2.LINE_8, shift=4)
    return canvas > 0, np.full(canvas.shape, float(depth.mean()), np.float32)


@pytest.mark.parametrize("z_m", [0.0, 0.3, 0.6])
def test_mask_coverage_does_not_over_count_raised_cloth(kinect: Camera, z_m: float) -> None:
    grid = ClothGrid(16, 0.4, 0.4)
    v = placed(grid, (0.55, 0.05), z_m=z_m)
    mask, depth = rasterised_view(kinect, v, grid.faces)
    assert mask.sum() == pytest.approx(0.16 * (605 / (1.0 - z_m)) ** 2, rel=0.02)  # bigger when nearer
    assert coverage_from_mask(mask, depth, kinect, 0.16) == pytest.approx(1.0, abs=0.02)
    assert coverage_from_mask(mask, depth, kinect, 0.16) == pytest.approx(
        coverage_from_vertices(v, grid.faces, 0.16), abs=0.02)


def test_mask_and_mesh_coverage_agree_on_a_folded_cloth(kinect: Camera) -> None:
    grid = ClothGrid(17, 0.5, 0.5)
    v = folded_in_half(grid) + [CENTRE_XY_M[0], CENTRE_XY_M[1], 0.004]
    mask, depth = rasterised_view(kinect, v, grid.faces)
    assert coverage_from_mask(mask, depth, kinect, 0.25) == pytest.approx(0.5, abs=0.02)


# --- errors ----------------------------------------------------------------------------------------------
def test_mask_and_depth_shapes_must_match(kinect: Camera) -> None:
    with pytest.raises(ValueError, match=r"mask shape \(720, 1280\) differs from depth shape \(720, 1279\)"):
        coverage_from_mask(np.zeros((720, 1280), bool), np.ones((720, 1279), np.float32), kinect, 0.25)


@pytest.mark.parametrize("area", [0.0, -0.25])
def test_flat_area_must_be_positive(kinect: Camera, area: float) -> None:
    with pytest.raises(ValueError, match="flat cloth area must be positive"):
        coverage_from_mask(np.zeros((720, 1280), bool), np.ones((720, 1280), np.float32), kinect, area)
    grid = ClothGrid(8, 0.3, 0.3)
    with pytest.raises(ValueError, match="flat cloth area must be positive"):
        coverage_from_vertices(grid.vertices, grid.faces, area)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_vertices_raise(bad: float) -> None:
    grid = ClothGrid(8, 0.3, 0.3)
    v = grid.vertices.copy()
    v[5, 0] = bad
    with pytest.raises(ValueError, match="cloth vertices are not finite"):
        coverage_from_vertices(v, grid.faces, 0.09)
