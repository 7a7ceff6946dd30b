"""Pinhole camera model: intrinsics, extrinsics and every pixel <-> world conversion.

Conventions (stated once):
- Pixel coordinates are continuous (u right, v down); integer pixel (i, j) covers [i, i+1) x [j, j+1),
  so its centre is (i + 0.5, j + 0.5) and the principal point of a centred camera is (W/2, H/2).
- The camera's optical frame has z along the view, x right, y down (ROS `*_optical_frame`).
- `T_world_cam` is the pose of the optical frame in the world (4x4, metres). Depth is the optical-frame
  z of the surface seen by a pixel [m] (what a Kinect's depth image holds), not the ray length.

The top-down camera looks straight down at the workspace centre with image up = world +x (away from
the robot), so image right = world -y.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of an image of `width_px` x `height_px`."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float

    def __post_init__(self) -> None:
        if not (8 <= self.width_px <= 8192 and 8 <= self.height_px <= 8192):
            raise ValueError(f"image size {self.width_px} x {self.height_px} px must be within 8..8192 per side")
        for name in ("fx_px", "fy_px"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"camera {name} = {value!r} must be a positive focal length in pixels")
        for name in ("cx_px", "cy_px"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"camera {name} = {getattr(self, name)!r} is not finite")

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) float64 K matrix."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    def crop_resize(self, u0_px: int, v0_px: int, width_px: int, height_px: int, out_width_px: int,
                    out_height_px: int) -> CameraIntrinsics:
        """Intrinsics of the image cropped to [u0, u0+width) x [v0, v0+height) then resized to `out_*`."""
        inside = 0 <= u0_px and u0_px + width_px <= self.width_px and 0 <= v0_px and v0_px + height_px <= self.height_px
        if not inside:
            raise ValueError(
                f"crop [{u0_px}, {u0_px + width_px}) x [{v0_px}, {v0_px + height_px}) lies outside the "
                f"{self.width_px} x {self.height_px} image"
            )
        sx, sy = out_width_px / width_px, out_height_px / height_px
        return CameraIntrinsics(
            width_px=out_width_px,
            height_px=out_height_px,
            fx_px=self.fx_px * sx,
            fy_px=self.fy_px * sy,
            cx_px=(self.cx_px - u0_px) * sx,
            cy_px=(self.cy_px - v0_px) * sy,
        )

    def centre_square(self, out_side_px: int) -> CameraIntrinsics:
        """The largest centred square crop, resized to `out_side_px`: the policy's view of this camera."""
        side = min(self.width_px, self.height_px)
        u0, v0 = (self.width_px - side) // 2, (self.height_px - side) // 2
        return self.crop_resize(u0, v0, side, side, out_side_px, out_side_px)


def top_down_pose(centre_xy_m: tuple[float, float], height_m: float) -> np.ndarray:
    """(4, 4) T_world_cam of a camera `height_m` above the table, looking straight down, image up = +x."""
    if not (math.isfinite(height_m) and height_m > 0.1):
        raise ValueError(f"camera height {height_m!r} m must be above 0.1 m")
    pose = np.eye(4)
    pose[:3, 0] = (0.0, -1.0, 0.0)  # optical x (image right) = world -y
    pose[:3, 1] = (-1.0, 0.0, 0.0)  # optical y (image down) = world -x
    pose[:3, 2] = (0.0, 0.0, -1.0)  # optical z (view) = world -z
    pose[:3, 3] = (centre_xy_m[0], centre_xy_m[1], height_m)
    return pose


@dataclass(frozen=True)
class Camera:
    """A posed pinhole camera with near/far clip planes for rendering."""

    intrinsics: CameraIntrinsics
    T_world_cam: np.ndarray = field(repr=False)
    near_m: float = 0.05
    far_m: float = 3.0

    def __post_init__(self) -> None:
        pose = np.asarray(self.T_world_cam, dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError("T_world_cam must be a finite 4x4 matrix")
        rot = pose[:3, :3]
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
            raise ValueError("T_world_cam rotation is not a proper rotation matrix")
        if not 0 < self.near_m < self.far_m:
            raise ValueError(f"clip planes near {self.near_m} m / far {self.far_m} m need 0 < near < far")
        object.__setattr__(self, "T_world_cam", pose)

    @property
    def T_cam_world(self) -> np.ndarray:
        """(4, 4) inverse of T_world_cam."""
        inv = np.eye(4)
        rot = self.T_world_cam[:3, :3]
        inv[:3, :3] = rot.T
        inv[:3, 3] = -rot.T @ self.T_world_cam[:3, 3]
        return inv

    def with_intrinsics(self, intrinsics: CameraIntrinsics) -> Camera:
        """The same pose with other intrinsics (e.g. the policy's crop of this camera)."""
        return replace(self, intrinsics=intrinsics)

    # --- conversions -------------------------------------------------------------------------
    def world_to_pixel(self, points_world_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project (..., 3) world points [m] to (..., 2) continuous pixels (u, v) and (...) depth [m]."""
        pts = np.asarray(points_world_m, dtype=float)
        cam = pts @ self.T_cam_world[:3, :3].T + self.T_cam_world[:3, 3]
        depth = cam[..., 2]
        k = self.intrinsics
        with np.errstate(divide="ignore", invalid="ignore"):
            u = k.fx_px * cam[..., 0] / depth + k.cx_px
            v = k.fy_px * cam[..., 1] / depth + k.cy_px
        return np.stack([u, v], axis=-1), depth

    def pixel_to_world(self, pixels_uv: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """Back-project (..., 2) continuous pixels with (...) depth [m] to (..., 3) world points [m]."""
        uv = np.asarray(pixels_uv, dtype=float)
        depth = np.asarray(depth_m, dtype=float)
        k = self.intrinsics
        cam = np.stack(
            [(uv[..., 0] - k.cx_px) / k.fx_px * depth, (uv[..., 1] - k.cy_px) / k.fy_px * depth, depth], axis=-1
        )
        return cam @ self.T_world_cam[:3, :3].T + self.T_world_cam[:3, 3]

    def pixel_to_plane(self, pixels_uv: np.ndarray, plane_z_m: float = 0.0) -> np.ndarray:
        """Intersect the rays of (..., 2) pixels with the horizontal plane z = `plane_z_m`: (..., 3) [m]."""
        uv = np.asarray(pixels_uv, dtype=float)
        k = self.intrinsics
        ray_cam = np.stack(
            [(uv[..., 0] - k.cx_px) / k.fx_px, (uv[..., 1] - k.cy_px) / k.fy_px, np.ones(uv.shape[:-1])], axis=-1
        )
        ray_world = ray_cam @ self.T_world_cam[:3, :3].T
        origin = self.T_world_cam[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (plane_z_m - origin[2]) / ray_world[..., 2]
        return origin + t[..., None] * ray_world

    def pixel_index(self, pixels_uv: np.ndarray) -> np.ndarray:
        """(..., 2) int pixel indices (column, row) of continuous pixels, clipped into the image."""
        uv = np.floor(np.asarray(pixels_uv, dtype=float)).astype(np.int64)
        uv[..., 0] = np.clip(uv[..., 0], 0, self.intrinsics.width_px - 1)
        uv[..., 1] = np.clip(uv[..., 1], 0, self.intrinsics.height_px - 1)
        return uv

    def pixel_footprint_m2(self, depth_m: np.ndarray) -> np.ndarray:
        """Area [m^2] of a fronto-parallel surface patch seen by one pixel at `depth_m` [m]."""
        depth = np.asarray(depth_m, dtype=float)
        return (depth / self.intrinsics.fx_px) * (depth / self.intrinsics.fy_px)

    # --- OpenGL-style matrices for PyBullet's renderer ------------------------------------------
    def view_matrix_gl(self) -> list[float]:
        """Column-major 4x4 view matrix (world -> OpenGL eye frame: x right, y up, looking along -z)."""
        flip = np.diag([1.0, -1.0, -1.0, 1.0])  # optical (y down, z forward) -> GL eye (y up, z back)
        view = flip @ self.T_cam_world
        return view.T.reshape(-1).tolist()

    def projection_matrix_gl(self) -> list[float]:
        """Column-major 4x4 projection matrix matching these intrinsics exactly (off-centre frustum)."""
        k, n, f = self.intrinsics, self.near_m, self.far_m
        left = -k.cx_px / k.fx_px * n
        right = (k.width_px - k.cx_px) / k.fx_px * n
        top = k.cy_px / k.fy_px * n
        bottom = -(k.height_px - k.cy_px) / k.fy_px * n
        proj = np.array(
            [
                [2 * n / (right - left), 0.0, (right + left) / (right - left), 0.0],
                [0.0, 2 * n / (top - bottom), (top + bottom) / (top - bottom), 0.0],
                [0.0, 0.0, -(f + n) / (f - n), -2 * f * n / (f - n)],
                [0.0, 0.0, -1.0, 0.0],
            ]
        )
        return proj.T.reshape(-1).tolist()

    def depth_from_buffer(self, zbuffer: np.ndarray) -> np.ndarray:
        """Metric optical-frame depth [m] from an OpenGL depth buffer in [0, 1]."""
        zb = np.asarray(zbuffer, dtype=np.float64)
        n, f = self.near_m, self.far_m
        return (f * n / (f - (f - n) * zb)).astype(np.float32)


@dataclass(frozen=True)
class CameraConfig:
    """The top-down Kinect-like camera. Defaults: Azure Kinect DK colour camera in 1280 x 720 mode."""

    width_px: int = 1280
    """Colour/depth image width [px]."""
    height_px: int = 720
    """Colour/depth image height [px]."""
    fx_px: float = 605.0
    """Horizontal focal length [px] (about 93 deg horizontal field of view at 1280 px)."""
    fy_px: float = 605.0
    """Vertical focal length [px]."""
    height_above_table_m: float = 1.0
    """Height of the optical centre above the table top [m]."""
    policy_side_px: int = 128
    """Side of the policy's square view: the centred square crop of this camera, resized [px]."""
    depth_noise_std_m: float = 0.0
    """Standard deviation of Gaussian depth noise added by the camera node [m] (0 = none)."""

    def __post_init__(self) -> None:
        if not (16 <= self.policy_side_px <= 1024):
            raise ValueError(f"camera.policy_side_px = {self.policy_side_px} must be in [16, 1024]")
        if not (0.3 <= self.height_above_table_m <= 3.0):
            raise ValueError(f"camera.height_above_table_m = {self.height_above_table_m} must be in [0.3, 3.0] m")
        if not (0.0 <= self.depth_noise_std_m <= 0.05):
            raise ValueError(f"camera.depth_noise_std_m = {self.depth_noise_std_m} must be in [0, 0.05] m")
        self.intrinsics()  # validates the sizes and focal lengths

    def intrinsics(self) -> CameraIntrinsics:
        """Full-resolution intrinsics, principal point at the image centre."""
        return CameraIntrinsics(self.width_px, self.height_px, self.fx_px, self.fy_px,
                                self.width_px / 2.0, self.height_px / 2.0)

    def camera(self, centre_xy_m: tuple[float, float]) -> Camera:
        """The full-resolution camera above `centre_xy_m` (normally the workspace centre)."""
        return Camera(self.intrinsics(), top_down_pose(centre_xy_m, self.height_above_table_m))

    def policy_camera(self, centre_xy_m: tuple[float, float]) -> Camera:
        """The policy's square view: same pose, centred square crop resized to `policy_side_px`."""
        full = self.camera(centre_xy_m)
        return full.with_intrinsics(full.intrinsics.centre_square(self.policy_side_px))
