"""The policy's observation beyond the cloth view (qdp_perception.core.cloth_view, whose `Observation` it acts
on): rotations and the pixel <-> world mapping.

- `rotate` turns an observation about the image centre by an angle; `unrotate_pixel` maps a pixel chosen
  in the rotated image back to the original one. Pixel (i, j) has its centre at (i + 0.5, j + 0.5).
- `correct_pick` moves a pick that misses the cloth onto the nearest cloth pixel within a radius (the
  paper's evaluation protocol).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from qdp_perception.core.cloth_view import Observation


# --- rotation --------------------------------------------------------------------------------------------
def _rotation_matrix(side_px: int, angle_deg: float) -> np.ndarray:
    """(2, 3) affine map from original to rotated pixel-centre coordinates (counter-clockwise on screen)."""
    c = (side_px - 1) / 2.0  # OpenCV puts pixel centres at integers
    return cv2.getRotationMatrix2D((c, c), angle_deg, 1.0)


def rotate_image(image: np.ndarray, angle_deg: float, nearest: bool = False, border: float = 0.0) -> np.ndarray:
    """Rotate a square (D, D) image about its centre by `angle_deg`."""
    side = image.shape[0]
    flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    src = image.astype(np.uint8) if image.dtype == bool else image
    out = cv2.warpAffine(src, _rotation_matrix(side, angle_deg), (side, side), flags=flags,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=border)
    return out.astype(bool) if image.dtype == bool else out


@dataclass(frozen=True)
class RotatedView:
    """An observation's images rotated by `angle_deg` (the camera stays that of the unrotated view)."""

    gray: np.ndarray
    pick_mask: np.ndarray
    workspace_mask: np.ndarray
    angle_deg: float


def background_gray(gray: np.ndarray) -> float:
    """The table's gray value: the median of the image border."""
    border = np.concatenate([gray[0], gray[-1], gray[:, 0], gray[:, -1]])
    return float(np.median(border))


def rotate(obs: Observation, angle_deg: float) -> RotatedView:
    """The observation's gray image and masks rotated about the image centre; new corners show table."""
    if angle_deg == 0.0:
        return RotatedView(obs.gray, obs.pick_mask(), obs.workspace_mask, 0.0)
    return RotatedView(
        gray=rotate_image(obs.gray, angle_deg, border=background_gray(obs.gray)),
        pick_mask=rotate_image(obs.pick_mask(), angle_deg, nearest=True),
        workspace_mask=rotate_image(obs.workspace_mask, angle_deg, nearest=True),
        angle_deg=angle_deg,
    )


def unrotate_pixel(uv: tuple[int, int], side_px: int, angle_deg: float) -> tuple[int, int]:
    """The integer pixel of the original image that integer pixel `uv` of the rotated image shows."""
    if angle_deg == 0.0:
        return int(uv[0]), int(uv[1])
    inverse = cv2.invertAffineTransform(_rotation_matrix(side_px, angle_deg))
    u, v = inverse @ np.array([uv[0], uv[1], 1.0])
    return (int(np.clip(round(u), 0, side_px - 1)), int(np.clip(round(v), 0, side_px - 1)))


def rotate_pixel(uv: tuple[int, int], side_px: int, angle_deg: float) -> tuple[int, int]:
    """Where integer pixel `uv` of the original image lands in the image rotated by `angle_deg`."""
    return unrotate_pixel(uv, side_px, -angle_deg)


# --- acting on pixels --------------------------------------------------------------------------------------
def correct_pick(uv: tuple[int, int], cloth_mask: np.ndarray, radius_px: int) -> tuple[int, int] | None:
    """`uv` if it is a cloth pixel, else the nearest cloth pixel within `radius_px`, else None."""
    u, v = uv
    if cloth_mask[v, u]:
        return uv
    rows, cols = np.nonzero(cloth_mask)
    if rows.size == 0:
        return None
    d2 = (cols - u) ** 2 + (rows - v) ** 2
    best = int(np.argmin(d2))
    if d2[best] > radius_px**2:
        return None
    return int(cols[best]), int(rows[best])


def pick_point_m(obs: Observation, uv: tuple[int, int]) -> np.ndarray:
    """(3,) world point of pixel `uv` at its measured depth (the cloth surface) [m], z clamped to >= 0."""
    depth = float(obs.depth_m[uv[1], uv[0]])
    point = obs.camera.pixel_to_world(np.array([uv[0] + 0.5, uv[1] + 0.5]), np.array(depth))
    if not np.all(np.isfinite(point)):
        point = obs.camera.pixel_to_plane(np.array([uv[0] + 0.5, uv[1] + 0.5]), 0.0)
    point[2] = max(float(point[2]), 0.0)
    return point


def place_point_m(obs: Observation, uv: tuple[int, int]) -> np.ndarray:
    """(3,) point of the table plane seen at pixel `uv` [m]."""
    return obs.camera.pixel_to_plane(np.array([uv[0] + 0.5, uv[1] + 0.5]), 0.0)


def angles_deg(count: int, span_deg: float = 180.0) -> tuple[float, ...]:
    """`count` rotation angles from 0 to `span_deg` inclusive (13 -> 0, 15, ..., 180)."""
    if count < 1:
        raise ValueError(f"rotation count {count} must be >= 1")
    if count == 1:
        return (0.0,)
    return tuple(float(a) for a in np.linspace(0.0, span_deg, count))


def wrap_deg(angle: float) -> float:
    """Angle in [0, 360)."""
    return math.fmod(math.fmod(angle, 360.0) + 360.0, 360.0)
