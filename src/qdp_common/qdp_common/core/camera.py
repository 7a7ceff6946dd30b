"""Camera model: pinhole intrinsics, extrinsics, every pixel <-> world conversion, the lens's distortion and the
calibration file (config/camera_calibration.yaml) that the sim's camera and policy_node both read.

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
from dataclasses import dataclass, field, fields, is_dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import yaml

from qdp_common.config import ConfigError, dataclass_from_dict
from qdp_common.fields import bounded, check_bounds
from qdp_common.paths import config_dir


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


# --- the calibration: one file for the sim's camera and policy_node ---------------------------------------
RATIONAL_POLYNOMIAL = "rational_polynomial"
"""The Azure Kinect driver's CameraInfo distortion model: OpenCV's rational model, k1 k2 p1 p2 k3 k4 k5 k6."""
PLUMB_BOB = "plumb_bob"
"""ROS's 5-coefficient model (k1 k2 p1 p2 k3): OpenCV's model with k4 = k5 = k6 = 0."""

_TOP_DOWN_QUATERNION_XYZW = (math.sqrt(0.5), -math.sqrt(0.5), 0.0, 0.0)
"""Orientation of `top_down_pose`: half a turn about (1, -1, 0) / sqrt(2)."""


def rotation_from_xyzw(quaternion_xyzw: tuple[float, float, float, float]) -> np.ndarray:
    """(3, 3) rotation of a unit quaternion (x, y, z, w); ValueError when it is not finite or far from unit.
    Entries within 1e-12 of 0 or +-1 are made exact: an axis-aligned calibration (the shipped top-down one) gives
    exactly `top_down_pose`'s matrix, so its renders and world points are bit for bit those of that pose."""
    q = np.asarray(quaternion_xyzw, dtype=float)
    norm = float(np.linalg.norm(q)) if q.shape == (4,) else math.nan
    if not (math.isfinite(norm) and abs(norm - 1.0) <= 1e-3):
        raise ValueError(f"quaternion_xyzw {list(quaternion_xyzw)} must be 4 finite numbers x y z w of norm 1 "
                         f"(within 1e-3), norm {norm:.6g}")
    x, y, z, w = q / norm
    rotation = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    snapped = np.round(rotation)
    return np.where(np.abs(rotation - snapped) < 1e-12, snapped, rotation) + 0.0  # + 0.0: no -0.0


@dataclass(frozen=True)
class CameraPose:
    """A pose as the calibration file writes it: position [m] and orientation (quaternion x y z w)."""

    xyz_m: tuple[float, float, float] = (0.51, 0.0, 1.0)
    """Origin of the camera's optical frame in the robot's base frame [m]."""
    quaternion_xyzw: tuple[float, float, float, float] = _TOP_DOWN_QUATERNION_XYZW
    """Orientation of the optical frame (z along the view, x right, y down) in the base frame."""

    def __post_init__(self) -> None:
        if len(self.xyz_m) != 3 or not all(math.isfinite(c) for c in self.xyz_m):
            raise ValueError(f"xyz_m {list(self.xyz_m)} must be 3 finite numbers [m]")
        rotation_from_xyzw(self.quaternion_xyzw)

    def matrix(self) -> np.ndarray:
        """(4, 4) homogeneous transform."""
        pose = np.eye(4)
        pose[:3, :3] = rotation_from_xyzw(self.quaternion_xyzw)
        pose[:3, 3] = self.xyz_m
        return pose


@dataclass(frozen=True)
class CameraCalibration:
    """The camera's calibration (config/camera_calibration.yaml): intrinsics, lens distortion, pose in the robot's
    base frame. The sim's camera renders with it; policy_node takes the camera's pose from it (its intrinsics and
    distortion from the driver's camera_info). Defaults: the shipped camera's geometry with no distortion, for code
    that loads no file (tests); `load_camera_calibration` requires every key."""

    width_px: int = 1280
    """Image width [px] (the Azure Kinect's 720P colour mode)."""
    height_px: int = 720
    """Image height [px]."""
    fx_px: float = 605.0
    """Horizontal focal length [px] (about 93 deg horizontal field of view at 1280 px)."""
    fy_px: float = 605.0
    """Vertical focal length [px]."""
    cx_px: float = 640.0
    """Principal point, horizontal [px], in qdp's pixel convention (pixel i covers [i, i+1))."""
    cy_px: float = 360.0
    """Principal point, vertical [px]."""
    distortion_model: Literal["rational_polynomial"] = RATIONAL_POLYNOMIAL
    """CameraInfo's distortion model (the Azure Kinect driver's)."""
    distortion: tuple[float, ...] = (0.0,) * 8
    """The rational model's k1 k2 p1 p2 k3 k4 k5 k6 (OpenCV's order; all 0 = a pinhole)."""
    T_base_camera: CameraPose = field(default_factory=CameraPose)
    """The colour camera's optical frame in the robot's base frame (qdp's `world`)."""

    def __post_init__(self) -> None:
        self.intrinsics()  # validates the sizes and focal lengths
        if len(self.distortion) != 8 or not all(math.isfinite(c) and abs(c) <= 100.0 for c in self.distortion):
            raise ValueError(f"distortion {list(self.distortion)} must be 8 finite numbers k1 k2 p1 p2 k3 k4 k5 k6 "
                             "within +-100 (OpenCV's rational model)")

    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(self.width_px, self.height_px, self.fx_px, self.fy_px, self.cx_px, self.cy_px)

    def lens(self) -> LensDistortion:
        """The lens model: distort a pinhole render, undistort a camera's image."""
        return LensDistortion(self.intrinsics(), self.distortion)

    def camera(self) -> Camera:
        """The posed pinhole camera (the undistorted image's)."""
        return Camera(self.intrinsics(), self.T_base_camera.matrix())

    def scaled(self, scale: float) -> CameraCalibration:
        """This camera at `scale` times its resolution (same field of view; distortion is in normalised
        coordinates, so it stays)."""
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"image scale {scale!r} must be positive")
        return replace(self, width_px=round(self.width_px * scale), height_px=round(self.height_px * scale),
                       fx_px=self.fx_px * scale, fy_px=self.fy_px * scale, cx_px=self.cx_px * scale,
                       cy_px=self.cy_px * scale)


class CameraCalibrationError(ValueError):
    """A camera calibration file that cannot be used; the text names the file, the key and what is expected."""


CALIBRATION_KEY = "camera_calibration"
"""Top-level key of the calibration file."""


def _calibration_template() -> str:
    return (f"{CALIBRATION_KEY}: {{width_px, height_px, fx_px, fy_px, cx_px, cy_px, distortion_model: "
            f"{RATIONAL_POLYNOMIAL}, distortion: [k1, k2, p1, p2, k3, k4, k5, k6], "
            "T_base_camera: {xyz_m: [x, y, z], quaternion_xyzw: [x, y, z, w]}}")


def _missing_keys(cls: type, data: object, prefix: str) -> list[str]:
    """Every field of dataclass `cls` (nested ones too) that `data` does not give."""
    if not isinstance(data, dict):
        return []
    missing = []
    for f in fields(cls):
        if f.name not in data:
            missing.append(prefix + f.name)
        elif is_dataclass(f.default_factory):
            missing += _missing_keys(f.default_factory, data[f.name], f"{prefix}{f.name}.")
    return missing


def load_camera_calibration(path: Path | str | None = None) -> CameraCalibration:
    """The calibration in `path` (default config/camera_calibration.yaml), every key required. A missing file,
    a missing key or a bad value raises CameraCalibrationError naming the file, the key and what is expected."""
    path = Path(path) if path else config_dir() / "camera_calibration.yaml"
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise CameraCalibrationError(f"camera calibration {path} cannot be read ({exc.strerror or exc}); expected "
                                     f"a YAML file {_calibration_template()}") from exc
    except yaml.YAMLError as exc:
        raise CameraCalibrationError(f"camera calibration {path} is not valid YAML: {exc}") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get(CALIBRATION_KEY), dict):
        raise CameraCalibrationError(f"camera calibration {path}: no mapping under the top-level key "
                                     f"{CALIBRATION_KEY!r}; expected {_calibration_template()}")
    data = doc[CALIBRATION_KEY]
    missing = _missing_keys(CameraCalibration, data, f"{CALIBRATION_KEY}.")
    if missing:
        raise CameraCalibrationError(f"camera calibration {path}: missing key(s) {missing}; expected "
                                     f"{_calibration_template()}")
    try:
        return dataclass_from_dict(CameraCalibration, data, where=f"camera calibration {path}: {CALIBRATION_KEY}")
    except ConfigError as exc:
        raise CameraCalibrationError(f"{exc}; expected {_calibration_template()}") from exc


# --- lens distortion ----------------------------------------------------------------------------------------
def _cv_matrix(k: CameraIntrinsics, offset_px: float = 0.0) -> np.ndarray:
    """K in OpenCV's pixel convention (pixel centres at integers: qdp's coordinate - 0.5), shifted by `offset_px`."""
    return np.array([[k.fx_px, 0.0, k.cx_px - 0.5 + offset_px], [0.0, k.fy_px, k.cy_px - 0.5 + offset_px],
                     [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class LensDistortion:
    """OpenCV's rational lens model (k1 k2 p1 p2 k3 k4 k5 k6) on `intrinsics`' image, both ways: `distort` turns a
    pinhole image into what the lens shows (the sim's camera), `undistort` the lens's image back into the pinhole
    image of the same intrinsics (what the policy sees). Each is one cv2.remap through a map made once. With all
    coefficients 0 both maps are the identity."""

    intrinsics: CameraIntrinsics
    coefficients: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.coefficients) != 8:
            raise ValueError(f"{len(self.coefficients)} distortion coefficients given; the rational model has 8 "
                             "(k1 k2 p1 p2 k3 k4 k5 k6)")

    @property
    def is_pinhole(self) -> bool:
        return not any(self.coefficients)

    @cached_property
    def source_map(self) -> tuple[np.ndarray, np.ndarray]:
        """(H, W) float32 x and y: for each pixel of the lens's image, the pixel of the pinhole image it shows
        (OpenCV's convention, pixel centres at integers; the inverse of the lens model, solved iteratively)."""
        k = self.intrinsics
        u, v = np.meshgrid(np.arange(k.width_px, dtype=np.float64), np.arange(k.height_px, dtype=np.float64))
        points = np.stack([u.ravel(), v.ravel()], axis=-1).reshape(-1, 1, 2)
        K = _cv_matrix(k)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
        ideal = cv2.undistortPoints(points, K, np.asarray(self.coefficients), R=None, P=K, criteria=criteria)
        ideal = ideal.reshape(k.height_px, k.width_px, 2).astype(np.float32)
        return ideal[..., 0], ideal[..., 1]

    @cached_property
    def margin_px(self) -> int:
        """How far outside the pinhole image the lens's image reaches [px]: render the pinhole image this much
        larger on every side, and the lens's image has no empty border (a real camera's has none)."""
        x, y = self.source_map
        k = self.intrinsics
        beyond = max(float(-x.min()), float(x.max()) - (k.width_px - 1), float(-y.min()), float(y.max()) -
                     (k.height_px - 1), 0.0)
        return math.ceil(beyond) + (1 if beyond > 0 else 0)

    def padded(self) -> CameraIntrinsics:
        """Intrinsics of the pinhole image `distort` takes: `margin_px` larger on every side."""
        m, k = self.margin_px, self.intrinsics
        return CameraIntrinsics(k.width_px + 2 * m, k.height_px + 2 * m, k.fx_px, k.fy_px, k.cx_px + m, k.cy_px + m)

    @cached_property
    def undistort_map(self) -> tuple[np.ndarray, np.ndarray]:
        """(H, W) float32 x and y: for each pixel of the pinhole image, where the lens's image shows it."""
        k = self.intrinsics
        K = _cv_matrix(k)
        return cv2.initUndistortRectifyMap(K, np.asarray(self.coefficients), None, K, (k.width_px, k.height_px),
                                           cv2.CV_32FC1)

    def distort(self, pinhole: np.ndarray, nearest: bool = False) -> np.ndarray:
        """The lens's (H, W[, C]) image of a pinhole image rendered with `padded()` intrinsics. `nearest` for
        depth (no blend across an edge); no reading (NaN) where the pinhole image has none."""
        p = self.padded()
        if pinhole.shape[:2] != (p.height_px, p.width_px):
            raise ValueError(f"pinhole image {pinhole.shape[:2]} is not the padded {p.height_px} x {p.width_px} "
                             f"(margin {self.margin_px} px)")
        x, y = self.source_map
        m = self.margin_px
        return _remap(pinhole, x + m, y + m, nearest)

    def undistort(self, image: np.ndarray, nearest: bool = False) -> np.ndarray:
        """The pinhole (H, W[, C]) image of the lens's `image` (same intrinsics). `nearest` for depth; pixels the
        lens does not see: colour repeats the image's edge, float images get NaN (no reading)."""
        k = self.intrinsics
        if image.shape[:2] != (k.height_px, k.width_px):
            raise ValueError(f"image {image.shape[:2]} does not match the camera's {k.height_px} x {k.width_px}")
        return _remap(image, *self.undistort_map, nearest)


def _remap(image: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, nearest: bool) -> np.ndarray:
    floating = image.dtype.kind == "f"
    return cv2.remap(image, map_x, map_y, cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT if floating else cv2.BORDER_REPLICATE,
                     borderValue=math.nan if floating else 0)


# --- the sim's camera ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CameraConfig:
    """The simulated camera (config/sim.yaml's `camera`): the calibration it renders with (loaded from
    config/camera_calibration.yaml by qdp_franka_sim.core.load, never written in sim.yaml), the policy's view of it
    and the depth noise it adds."""

    policy_side_px: int = bounded(128, 16, 1024)
    """Side of the policy's square view: the centred square crop of this camera, resized [px]."""
    depth_noise_std_m: float = bounded(0.0, 0.0, 0.05)
    """Standard deviation of Gaussian depth noise added by the camera node [m] (0 = none)."""
    calibration: CameraCalibration = field(default_factory=CameraCalibration, init=False)
    """Intrinsics, distortion and pose, from config/camera_calibration.yaml (`with_calibration`): not a field of
    sim.yaml nor a parameter of sim_node, so the geometry has one source."""

    def __post_init__(self) -> None:
        check_bounds(self, "camera.")

    def with_calibration(self, calibration: CameraCalibration) -> CameraConfig:
        """This camera with `calibration`'s geometry."""
        out = replace(self)
        object.__setattr__(out, "calibration", calibration)
        return out

    def intrinsics(self) -> CameraIntrinsics:
        """Full-resolution intrinsics."""
        return self.calibration.intrinsics()

    def camera(self) -> Camera:
        """The full-resolution pinhole camera at the calibration's pose."""
        return self.calibration.camera()

    def policy_camera(self) -> Camera:
        """The policy's square view: same pose, centred square crop resized to `policy_side_px`."""
        full = self.camera()
        return full.with_intrinsics(full.intrinsics.centre_square(self.policy_side_px))
