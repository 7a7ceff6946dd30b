"""Messages of the simulated cloth <-> numpy: the cloth as a point cloud (the arm's joint states and torque commands
are qdp_common.ros.joints, shared with the nodes a real cell keeps)."""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from qdp_common.ros.convert import WORLD_FRAME, MessageError, ns_from_time, time_from_ns

_CLOUD_FIELDS = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                 for i, n in enumerate(("x", "y", "z", "rgb"))]


def cloth_cloud_msg(stamp_ns: int, vertices_m: np.ndarray, grid_per_edge: int,
                    rgba: tuple[float, float, float, float]) -> PointCloud2:
    """The cloth's vertices as an organised point cloud (height = width = N, point (r, c) = vertex r*N+c),
    coloured with the cloth's colour (the ROS packed-float `rgb` convention)."""
    v = np.asarray(vertices_m, dtype=np.float32)
    n = grid_per_edge
    if v.shape != (n * n, 3):
        raise MessageError(f"cloth vertices have shape {v.shape}, expected ({n * n}, 3)")
    r, g, b = (int(round(255 * c)) for c in rgba[:3])
    packed = np.array([(r << 16) | (g << 8) | b], dtype=np.uint32).view(np.float32)[0]
    points = np.empty((n * n, 4), dtype=np.float32)
    points[:, :3] = v
    points[:, 3] = packed
    msg = PointCloud2(height=n, width=n, fields=_CLOUD_FIELDS, is_bigendian=False, point_step=16,
                      row_step=16 * n, is_dense=True)
    msg.data = points.tobytes()
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    return msg


def cloth_cloud_arrays(msg: PointCloud2) -> tuple[int, np.ndarray, tuple[float, float, float, float]]:
    """(stamp [ns], (N*N, 3) float64 vertices [m], rgba) of a cloth point cloud made by cloth_cloud_msg."""
    if [f.name for f in msg.fields] != ["x", "y", "z", "rgb"] or msg.point_step != 16 or msg.height != msg.width:
        raise MessageError("cloth cloud must be an organised N x N cloud with float32 fields x, y, z, rgb")
    points = np.frombuffer(bytes(msg.data), dtype=np.float32).reshape(-1, 4)
    packed = int(points[0, 3:4].view(np.uint32)[0]) if len(points) else 0
    rgba = (((packed >> 16) & 255) / 255.0, ((packed >> 8) & 255) / 255.0, (packed & 255) / 255.0, 1.0)
    return ns_from_time(msg.header.stamp), points[:, :3].astype(np.float64), rgba
