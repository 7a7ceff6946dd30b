"""The cloth's view from a top-down camera, ROS-free: the centred square of an image at D x D with its depth-based
cloth mask and workspace mask (`policy_view`), and the arm's pixels shown as bare table (`mask_robot`,
`ClothViewer`). The policy decides on this view and the camera's coverage is measured on it
(qdp_perception.core.camera_coverage), so both see the cloth alike.

- `policy_view` crops the centred square of a camera image (any size) and resizes it to D x D, with the
  matching intrinsics (`CameraIntrinsics.centre_square`), so the Kinect stream and the sim's direct
  128 px render give the same observation.
- `Observation` holds the (D, D) float32 gray image in [0, 1], the depth [m], the cloth mask (cloth pixels,
  from depth: anything standing above the table) and the workspace mask (pixels whose table point lies in
  the workspace), plus the camera of the view.
- `mask_robot` shows the pixels a robot self-filter found as bare table (the policy never saw the arm in
  training).
"""

from __future__ import annotations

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


class ClothViewer:
    """The view of one camera image at `side_px` with the arm shown as bare table: what the policy decides on and
    what the camera's coverage is measured on."""

    def __init__(self, side_px: int, workspace: Workspace) -> None:
        self.side_px = int(side_px)
        self.workspace = workspace
        self.self_filter = None  # RobotSelfFilter, made at the first image with the arm in it

    def observe(self, rgb: np.ndarray, depth_m: np.ndarray, camera: Camera, arm_q_rad: np.ndarray | None = None
                ) -> Observation:
        """The view of one camera image. `arm_q_rad`: the arm's (7,) joint positions when the image was taken
        [rad]; its pixels are then shown as bare table (RobotSelfFilter, mask_robot). None: the image is used as
        is."""
        obs = policy_view(rgb, depth_m, camera, self.side_px, self.workspace)
        if arm_q_rad is None:
            return obs
        if self.self_filter is None:
            from qdp_perception.core.self_filter import RobotSelfFilter  # deferred: loads the robot's meshes

            self.self_filter = RobotSelfFilter()
        return mask_robot(obs, self.self_filter.mask(arm_q_rad, obs.camera))
