"""Images, camera info and the camera pose <-> numpy and qdp_common's Camera and LensDistortion.

Depth as the Azure Kinect ROS driver writes it: 16UC1 in millimetres (its default) or 32FC1 in metres, 0 = no
reading in both (never NaN). In numpy, no reading is NaN (the float depth the core takes); a 0 read from either
encoding becomes NaN, never 0 m.
"""

from __future__ import annotations

import cv2
import numpy as np
import pinocchio as pin
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import CameraInfo, Image

from qdp_common.core.camera import PLUMB_BOB, RATIONAL_POLYNOMIAL, Camera, CameraIntrinsics, LensDistortion
from qdp_common.ros.convert import time_from_ns

_CHANNELS = {"bgra8": 4, "rgba8": 4, "bgr8": 3, "rgb8": 3}
DEPTH_ENCODINGS = ("16UC1", "32FC1")
"""What depth_to_rgb/image_raw may hold: 16UC1 [mm] or 32FC1 [m], 0 = no reading."""
_DISTORTION_COUNT = {RATIONAL_POLYNOMIAL: 8, PLUMB_BOB: 5}


class ImageError(ValueError):
    """An image message this project cannot read; the text says why."""


def _header(msg: Image | CameraInfo, stamp_ns: int, frame_id: str) -> None:
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.header.frame_id = frame_id


def colour_msg(rgb: np.ndarray, stamp_ns: int, frame_id: str) -> Image:
    """bgra8 Image (the Azure Kinect driver's rgb/image_raw) of (H, W, 3) uint8 RGB."""
    bgra = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGRA)
    h, w = bgra.shape[:2]
    msg = Image(height=h, width=w, encoding="bgra8", is_bigendian=0, step=4 * w)
    msg.data = bgra.tobytes()
    _header(msg, stamp_ns, frame_id)
    return msg


def depth_msg(depth_m: np.ndarray, stamp_ns: int, frame_id: str, encoding: str = "32FC1") -> Image:
    """Depth Image of (H, W) float32 depth [m] (NaN = no reading) as the driver writes it: 16UC1 in millimetres or
    32FC1 in metres, no reading (NaN, or no depth above 0) as 0 in both."""
    depth = np.asarray(depth_m, dtype=np.float32)
    h, w = depth.shape
    valid = np.isfinite(depth) & (depth > 0)
    if encoding == "32FC1":
        data, step = np.where(valid, depth, np.float32(0.0)).astype(np.float32).tobytes(), 4 * w
    elif encoding == "16UC1":
        mm = np.where(valid, np.round(depth * 1000.0), 0).clip(0, 65535).astype(np.uint16)
        data, step = mm.tobytes(), 2 * w
    else:
        raise ImageError(f"depth encoding {encoding!r} is not one of {list(DEPTH_ENCODINGS)}")
    msg = Image(height=h, width=w, encoding=encoding, is_bigendian=0, step=step)
    msg.data = data
    _header(msg, stamp_ns, frame_id)
    return msg


def rgb_array(msg: Image) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a bgra8 / rgba8 / bgr8 / rgb8 Image."""
    channels = _CHANNELS.get(msg.encoding)
    if channels is None:
        raise ImageError(f"colour encoding {msg.encoding!r} not supported (bgra8, rgba8, bgr8, rgb8)")
    raw = np.frombuffer(msg.data, np.uint8)  # zero-copy view of the message's buffer
    img = raw.reshape(msg.height, msg.step)[:, : msg.width * channels].reshape(msg.height, msg.width, channels)
    code = {"bgra8": cv2.COLOR_BGRA2RGB, "rgba8": cv2.COLOR_RGBA2RGB, "bgr8": cv2.COLOR_BGR2RGB}.get(msg.encoding)
    return cv2.cvtColor(img, code) if code is not None else img.copy()  # one pass, about 1 ms at 720p


def depth_array(msg: Image) -> np.ndarray:
    """(H, W) float32 depth [m] of a 16UC1 (millimetres) or 32FC1 (metres) Image; 0 (no reading, in both
    encodings) and NaN become NaN. ImageError for any other encoding, naming what is expected."""
    order = ">" if msg.is_bigendian else "<"
    if msg.encoding == "16UC1":
        raw = np.frombuffer(msg.data, f"{order}u2").reshape(msg.height, msg.step // 2)[:, : msg.width]
        return np.where(raw > 0, raw.astype(np.float32) / np.float32(1000.0), np.float32(np.nan))
    if msg.encoding == "32FC1":
        raw = np.frombuffer(msg.data, f"{order}f4").reshape(msg.height, msg.step // 4)[:, : msg.width]
        return np.where(raw > 0, raw, np.float32(np.nan)).astype(np.float32)
    raise ImageError(f"depth image encoding {msg.encoding!r} cannot be read: expected 16UC1 (millimetres, the Azure "
                     "Kinect ROS driver's default) or 32FC1 (metres), 0 = no reading")


def float_image_msg(image: np.ndarray, stamp_ns: int, frame_id: str) -> Image:
    """32FC1 Image of a (H, W) float array as it is (NaN kept): for views such as the Q-maps, not for depth."""
    values = np.ascontiguousarray(image, dtype=np.float32)
    h, w = values.shape
    msg = Image(height=h, width=w, encoding="32FC1", is_bigendian=0, step=4 * w)
    msg.data = values.tobytes()
    _header(msg, stamp_ns, frame_id)
    return msg


def camera_info_msg(camera: Camera, stamp_ns: int, frame_id: str, distortion: tuple[float, ...] = (0.0,) * 8
                    ) -> CameraInfo:
    """CameraInfo of a Camera seen through a lens of `distortion` (the driver's rational_polynomial: k1 k2 p1 p2 k3
    k4 k5 k6); K and P are the camera's intrinsics."""
    k = camera.intrinsics
    msg = CameraInfo(height=k.height_px, width=k.width_px, distortion_model=RATIONAL_POLYNOMIAL,
                     d=[float(c) for c in distortion])
    msg.k = [k.fx_px, 0.0, k.cx_px, 0.0, k.fy_px, k.cy_px, 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [k.fx_px, 0.0, k.cx_px, 0.0, 0.0, k.fy_px, k.cy_px, 0.0, 0.0, 0.0, 1.0, 0.0]
    _header(msg, stamp_ns, frame_id)
    return msg


def pose_msg(T_world_cam: np.ndarray, stamp_ns: int, world_frame: str = "world") -> PoseStamped:
    """PoseStamped of the camera's optical frame in the world (stands in for a static TF: no tf2 here)."""
    T = np.asarray(T_world_cam, dtype=float)
    msg = PoseStamped()
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.header.frame_id = world_frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(c) for c in T[:3, 3])
    x, y, z, w = _quaternion_xyzw(T[:3, :3])
    msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z, msg.pose.orientation.w = x, y, z, w
    return msg


def intrinsics_from_info(info: CameraInfo) -> CameraIntrinsics:
    """The pinhole intrinsics (K) of a CameraInfo."""
    k = info.k
    return CameraIntrinsics(int(info.width), int(info.height), float(k[0]), float(k[4]), float(k[2]), float(k[5]))


def lens_from_info(info: CameraInfo) -> LensDistortion:
    """The lens of a CameraInfo: K and D of `rational_polynomial` (8 coefficients) or `plumb_bob` (5, the rational
    model's k4 = k5 = k6 = 0). ImageError for another model or count."""
    count = _DISTORTION_COUNT.get(info.distortion_model)
    d = [float(c) for c in info.d]
    if count is None or len(d) not in (count, 0):
        raise ImageError(f"camera_info distortion_model {info.distortion_model!r} with {len(d)} coefficients cannot "
                         f"be undone: expected {RATIONAL_POLYNOMIAL} (8: k1 k2 p1 p2 k3 k4 k5 k6) or {PLUMB_BOB} (5)")
    return LensDistortion(intrinsics_from_info(info), tuple(d + [0.0] * (8 - len(d))))


def camera_from_msgs(info: CameraInfo, pose: PoseStamped) -> Camera:
    """The Camera (intrinsics from `info`, T_world_cam from `pose`) that the images of `info` were taken with."""
    intrinsics = intrinsics_from_info(info)
    o, p = pose.pose.orientation, pose.pose.position
    T = np.eye(4)
    T[:3, :3] = _rotation_from_xyzw(o.x, o.y, o.z, o.w)
    T[:3, 3] = (p.x, p.y, p.z)
    return Camera(intrinsics, T)


def _quaternion_xyzw(R: np.ndarray) -> tuple[float, float, float, float]:
    x, y, z, w = pin.Quaternion(np.asarray(R, dtype=float)).coeffs()
    return float(x), float(y), float(z), float(w)


def _rotation_from_xyzw(x: float, y: float, z: float, w: float) -> np.ndarray:
    q = pin.Quaternion(w, x, y, z)  # pinocchio's constructor takes w first
    q.normalize()
    return q.toRotationMatrix()
