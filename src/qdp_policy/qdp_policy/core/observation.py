"""The policy's observation: a D x D grayscale top view, its masks, rotations and pixel <-> world mapping.

- `policy_view` crops the centred square of a camera image (any size) and resizes it to D x D, with the
  matching intrinsics (`CameraIntrinsics.centre_square`), so the Kinect stream and the sim's direct
  128 px render give the same observation.
- `Observation` holds the (D, D) float32 gray image in [0, 1], the depth [m], the cloth mask (cloth pixels,
  from depth: anything standing above the table) and the workspace mask (pixels whose table point lies in
  the workspace), plus the camera of the view.
- `rotate` turns an observation about the image centre by an angle; `unrotate_pixel` maps a pixel chosen
  in the rotated image back to the original one. Pixel (i, j) has its centre at (i + 0.5, j + 0.5).
- `mask_robot` shows the pixels a robot self-filter found as bare table (the policy never saw the arm in
  training).
- `correct_pick` moves a pick that misses the cloth onto the nearest cloth pixel within a radius (the
  paper's evaluation protocol).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from qdp_common.core.camera import Camera
from qdp_common.workspace import Workspace

CLOTH_HEIGHT_THRESHOLD_M = 0.0015
"""A pixel is cloth when its surface stands this far above the table plane (the cloth is ~2 mm thick)."""


@dataclass(frozen=True)
class Observation:
    """One policy input and what is needed to act on it."""

    gray: np.ndarray
    """(D, D) float32 grayscale in [0, 1]."""
    depth_m: np.ndarray
    """(D, D) float32 depth [m] (optical z)."""
    cloth_mask: np.ndarray
    """(D, D) bool: pixels that see the cloth."""
    workspace_mask: np.ndarray
    """(D, D) bool: pixels whose table-plane point is inside the workspace."""
    camera: Camera
    """The camera of this (unrotated) view."""

    @property
    def side_px(self) -> int:
        return int(self.gray.shape[0])

    def pick_mask(self) -> np.ndarray:
        """(D, D) bool: where a pick may go (cloth inside the workspace)."""
        return self.cloth_mask & self.workspace_mask


def to_gray(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (H, W) float32 luminance in [0, 1]."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.shape} {rgb.dtype}")
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0


def centre_square_slices(height_px: int, width_px: int) -> tuple[slice, slice]:
    """Row and column slices of the largest centred square (as `CameraIntrinsics.centre_square` crops)."""
    side = min(width_px, height_px)
    u0, v0 = (width_px - side) // 2, (height_px - side) // 2
    return slice(v0, v0 + side), slice(u0, u0 + side)


def workspace_mask(camera: Camera, workspace: Workspace) -> np.ndarray:
    """(H, W) bool: pixels whose ray meets the table plane inside the workspace's x/y bounds and reach."""
    k = camera.intrinsics
    u, v = np.meshgrid(np.arange(k.width_px) + 0.5, np.arange(k.height_px) + 0.5)
    pts = camera.pixel_to_plane(np.stack([u, v], axis=-1), 0.0)
    return workspace.reachable_xy(pts[..., 0], pts[..., 1])


def cloth_mask_from_depth(depth_m: np.ndarray, camera: Camera) -> np.ndarray:
    """(H, W) bool: pixels whose surface stands above the table plane by CLOTH_HEIGHT_THRESHOLD_M or more."""
    table_depth = camera.T_world_cam[2, 3]  # camera looks straight down: table depth = camera height
    return np.isfinite(depth_m) & (depth_m < table_depth - CLOTH_HEIGHT_THRESHOLD_M)


def policy_view(rgb: np.ndarray, depth_m: np.ndarray, camera: Camera, side_px: int,
                workspace: Workspace) -> Observation:
    """Observation from a camera image of any size: centred square crop, resized to `side_px`."""
    k = camera.intrinsics
    if rgb.shape[:2] != (k.height_px, k.width_px) or depth_m.shape != (k.height_px, k.width_px):
        raise ValueError(f"image {rgb.shape[:2]} / depth {depth_m.shape} do not match the camera's "
                         f"{k.height_px} x {k.width_px} intrinsics")
    rows, cols = centre_square_slices(k.height_px, k.width_px)
    view_cam = camera.with_intrinsics(k.centre_square(side_px))
    gray = to_gray(np.ascontiguousarray(rgb[rows, cols]))
    depth = np.asarray(depth_m, dtype=np.float32)[rows, cols]
    if gray.shape[0] != side_px:
        gray = cv2.resize(gray, (side_px, side_px), interpolation=cv2.INTER_AREA)
        # _EXACT samples at each output pixel's centre; plain INTER_NEAREST samples its corner, which shifts
        # the depth (so the cloth mask) by ~half a pixel against the gray image and the intrinsics.
        depth = cv2.resize(depth, (side_px, side_px), interpolation=cv2.INTER_NEAREST_EXACT)
    return Observation(gray=gray, depth_m=depth, cloth_mask=cloth_mask_from_depth(depth, view_cam),
                       workspace_mask=workspace_mask(view_cam, workspace), camera=view_cam)


def mask_robot(obs: Observation, robot_mask: np.ndarray) -> Observation:
    """`obs` with the pixels of `robot_mask` ((D, D) bool, from qdp_perception.core.self_filter) shown as bare
    table: the depth of the table plane and the median gray of the other pixels that see neither cloth nor
    robot. The policy was trained on images without the arm; the depth-based cloth mask would take the arm for
    cloth. Cloth hidden under the arm stays hidden."""
    robot = np.asarray(robot_mask, dtype=bool)
    if robot.shape != obs.gray.shape:
        raise ValueError(f"robot mask {robot.shape} does not match the observation's {obs.gray.shape}")
    if not robot.any():
        return obs
    table = ~robot & ~obs.cloth_mask
    gray, depth = obs.gray.copy(), obs.depth_m.copy()
    gray[robot] = float(np.median(obs.gray[table])) if table.any() else 0.0
    depth[robot] = obs.camera.T_world_cam[2, 3]  # straight down: the table plane's depth is the camera's height
    return Observation(gray=gray, depth_m=depth, cloth_mask=cloth_mask_from_depth(depth, obs.camera),
                       workspace_mask=obs.workspace_mask, camera=obs.camera)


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
