"""Images, camera info and the camera pose <-> numpy and qdp_perception's Camera."""

from __future__ import annotations

import cv2
import numpy as np
import pinocchio as pin
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import CameraInfo, Image

from qdp_common.core.camera import Camera, CameraIntrinsics
from qdp_common.ros.convert import time_from_ns

_CHANNELS = {"bgra8": 4, "rgba8": 4, "bgr8": 3, "rgb8": 3}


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
    """Depth Image of (H, W) float32 depth [m]: 32FC1 in metres (NaN = no reading) or 16UC1 in millimetres
    (0 = none)."""
    depth = np.asarray(depth_m, dtype=np.float32)
    h, w = depth.shape
    if encoding == "32FC1":
        data, step = depth.tobytes(), 4 * w
    elif encoding == "16UC1":
        mm = np.where(np.isfinite(depth), np.round(depth * 1000.0), 0).clip(0, 65535).astype(np.uint16)
        data, step = mm.tobytes(), 2 * w
    else:
        raise ImageError(f"depth encoding {encoding!r} is not 32FC1 or 16UC1")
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
    """(H, W) float32 depth [m] of a 32FC1 (metres) or 16UC1 (millimetres, 0 = NaN) Image."""
    data = msg.data
    if msg.encoding == "32FC1":
        return np.frombuffer(data, np.float32).reshape(msg.height, msg.step // 4)[:, : msg.width].copy()
    if msg.encoding == "16UC1":
        mm = np.frombuffer(data, np.uint16).reshape(msg.height, msg.step // 2)[:, : msg.width].astype(np.float32)
        return np.where(mm > 0, mm / 1000.0, np.nan).astype(np.float32)
    raise ImageError(f"depth encoding {msg.encoding!r} not supported (32FC1, 16UC1)")


def camera_info_msg(camera: Camera, stamp_ns: int, frame_id: str) -> CameraInfo:
    """CameraInfo of a (distortion-free) Camera: the driver's rational_polynomial model with zero coefficients."""
    k = camera.intrinsics
    msg = CameraInfo(height=k.height_px, width=k.width_px, distortion_model="rational_polynomial", d=[0.0] * 8)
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


def camera_from_msgs(info: CameraInfo, pose: PoseStamped) -> Camera:
    """The Camera (intrinsics from `info`, T_world_cam from `pose`) that the images of `info` were taken with."""
    k = info.k
    intrinsics = CameraIntrinsics(int(info.width), int(info.height), float(k[0]), float(k[4]), float(k[2]), float(k[5]))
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
