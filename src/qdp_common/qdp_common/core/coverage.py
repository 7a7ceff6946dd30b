"""Cloth coverage: the area the cloth covers seen from above, over its flat area (r(s) = C(s) / C_max).

Two independent estimates that must agree:
- `coverage_from_mask`: from a top-down camera's cloth mask and depth image. Each cloth pixel counts
  with its footprint (depth/fx)(depth/fy), so a perspective camera does not over-count raised cloth.
  `covered_area_m2` is that area itself: of an image of the cloth spread flat, the flat area C_max.
- `coverage_from_vertices`: from the simulated mesh, each triangle projected onto the table and
  rasterised on its own (a single fillPoly over all triangles would use even-odd filling and cancel
  overlapping layers).
"""

from __future__ import annotations

import cv2
import numpy as np

from qdp_common.core.camera import Camera

_SUBPIXEL_BITS = 4


def covered_area_m2(mask: np.ndarray, depth_m: np.ndarray, camera: Camera) -> float:
    """The table area [m^2] a (H, W) bool cloth mask covers, from the (H, W) float32 depth [m] seen by `camera`
    (pixels without a reading, NaN, do not count). Of an image of the cloth spread flat, this is its flat area."""
    if mask.shape != depth_m.shape:
        raise ValueError(f"mask shape {mask.shape} differs from depth shape {depth_m.shape}")
    depth = depth_m[mask]
    depth = depth[np.isfinite(depth)]
    return float(camera.pixel_footprint_m2(depth).sum())


def coverage_from_mask(mask: np.ndarray, depth_m: np.ndarray, camera: Camera, flat_area_m2: float) -> float:
    """Coverage from a (H, W) bool cloth mask and (H, W) float32 depth [m] seen by `camera`."""
    if not flat_area_m2 > 0:
        raise ValueError(f"flat cloth area must be positive, got {flat_area_m2} m^2")
    return covered_area_m2(mask, depth_m, camera) / flat_area_m2


def coverage_from_vertices(vertices_m: np.ndarray, faces: np.ndarray, flat_area_m2: float,
                           resolution_m: float = 0.001) -> float:
    """Coverage from (V, 3) vertices [m] and (F, 3) int triangle indices, rasterised at `resolution_m`."""
    if flat_area_m2 <= 0:
        raise ValueError(f"flat cloth area must be positive, got {flat_area_m2} m^2")
    xy = np.asarray(vertices_m, dtype=np.float64)[:, :2]
    if not np.all(np.isfinite(xy)):
        raise ValueError("cloth vertices are not finite: cannot compute coverage")
    origin = xy.min(axis=0) - 2 * resolution_m
    size = np.ceil((xy.max(axis=0) - origin) / resolution_m).astype(int) + 3
    canvas = np.zeros((size[1], size[0]), dtype=np.uint8)
    # A pixel counts when its centre lies inside a triangle; OpenCV's edge rule is inclusive, so the
    # outline gains about one pixel row: +0.4 % on a 0.5 m cloth at 1 mm, +2 % on a 0.1 m square.
    scaled = np.round(((xy - origin) / resolution_m - 0.5) * (1 << _SUBPIXEL_BITS)).astype(np.int32)
    for tri in np.asarray(faces, dtype=np.int64):
        cv2.fillConvexPoly(canvas, scaled[tri], 1, lineType=cv2.LINE_8, shift=_SUBPIXEL_BITS)
    return float(np.count_nonzero(canvas) * resolution_m**2 / flat_area_m2)
