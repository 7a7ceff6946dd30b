"""A model-based robot self-filter: which pixels of a camera image see the arm, from its joint positions.

The top-down camera sees the Panda wherever it stands: even at the ready posture (robot.HOME_Q, where every
goal ends) its hand and upper links fill the near edge of the policy's view, and its depth stands above the
table, so the depth-based cloth mask takes it for cloth. The policy was trained with the fast gripper, in
images without an arm; shown the arm, it chose a different first move on 10 of 10 evaluation cloths. A real
system filters its own body out of the camera data from the robot model, the measured joint positions and the
camera calibration (as ROS's robot_self_filter does for point clouds); this does the same for images, with no
physics engine or renderer: Pinocchio's forward kinematics places the visual meshes of the robot model
(example-robot-data's Panda URDF, the meshes the simulator draws), the camera model projects their triangles,
and every pixel whose centre a triangle covers sees the robot. The mask is grown by `margin_px` for the edges
that resizing blends. `qdp_perception.core.cloth_view.mask_robot` then shows those pixels as bare table.

Measured against the simulator's own renderer (PyBullet's, the arm alone) at the policy's 128 x 128 view by
bench/self_filter.py. The robot's base is the world origin, as in the simulator; the fingers are drawn at
robot.FINGER_OPEN_M, where the simulated hand holds them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
import pinocchio as pin

from qdp_common.core.camera import Camera
from qdp_common.core.robot import ARM_JOINTS, FINGER_JOINTS, FINGER_OPEN_M

DEFAULT_MARGIN_PX = 2
"""Pixels added around the drawn robot (the policy's 128 px view blends one source pixel in 5.6 across an
edge; two cover it)."""
_PAIRS_PER_CHUNK = 1 << 22
"""(triangle, pixel) candidates tested at once by fill_triangles: bounds its memory (about 0.5 GB) on large
images, where one triangle can cover thousands of pixels."""


@dataclass(frozen=True)
class RobotMeshes:
    """The robot model with its visual meshes, as drawn by the self-filter."""

    model: pin.Model
    geometry: pin.GeometryModel
    vertices_m: tuple[np.ndarray, ...]
    """Per geometry object, its (V_i, 3) mesh vertices in the object's frame [m] (the mesh scale applied)."""
    triangles: np.ndarray
    """(T, 3) int64 indices into the vertices of all objects, stacked in object order."""
    q_index: np.ndarray
    """(9,) int: where the 7 arm joints, then the 2 finger joints, sit in the model's configuration vector."""


@lru_cache(maxsize=1)
def panda_meshes() -> RobotMeshes:
    """The Panda's model and visual meshes from example-robot-data (loaded once per process, about 1 s)."""
    import example_robot_data

    robot = example_robot_data.load("panda")
    vertices, triangles, offset = [], [], 0
    for obj in robot.visual_model.geometryObjects:
        mesh = obj.geometry
        if not hasattr(mesh, "tri_indices"):
            raise RuntimeError(f"self-filter: visual geometry {obj.name!r} is a {type(mesh).__name__}, not a mesh")
        # The mesh loader has applied obj.meshScale to the vertices already.
        v = np.array(mesh.vertices(), dtype=float)
        tris = (mesh.tri_indices(i) for i in range(mesh.num_tris))
        t = np.array([(f[0], f[1], f[2]) for f in tris], dtype=np.int64).reshape(-1, 3)
        vertices.append(v)
        triangles.append(t + offset)
        offset += len(v)
    q_index = np.array([robot.model.joints[robot.model.getJointId(n)].idx_q for n in ARM_JOINTS + FINGER_JOINTS])
    return RobotMeshes(robot.model, robot.visual_model, tuple(vertices), np.concatenate(triangles), q_index)


def fill_triangles(uv_px: np.ndarray, triangles: np.ndarray, height_px: int, width_px: int) -> np.ndarray:
    """(H, W) bool: the pixels whose centre (i + 0.5, j + 0.5) lies in (or on the edge of) one of `triangles`
    ((T, 3) indices into `uv_px`, (V, 2) continuous pixel coordinates). The union of the triangles, whatever
    their winding and overlap (one cv2.fillPoly over all of them would cancel overlaps, even-odd)."""
    corners = np.ascontiguousarray(np.asarray(triangles, dtype=np.int64).T)
    u_all, v_all = np.ascontiguousarray(uv_px[:, 0]), np.ascontiguousarray(uv_px[:, 1])
    # Pixel-centre columns, then rows, each triangle spans, clipped to the image: most triangles of a fine mesh
    # span none (they fall between pixel centres) and are dropped before the rest is computed.
    u = u_all[corners]
    i0 = np.maximum(np.ceil(u.min(axis=0) - 0.5), 0).astype(np.int64)
    i1 = np.minimum(np.floor(u.max(axis=0) - 0.5), width_px - 1).astype(np.int64)
    spans = np.flatnonzero(i1 >= i0)
    corners, u, i0, i1 = corners[:, spans], u[:, spans], i0[spans], i1[spans]
    v = v_all[corners]
    j0 = np.maximum(np.ceil(v.min(axis=0) - 0.5), 0).astype(np.int64)
    j1 = np.minimum(np.floor(v.max(axis=0) - 0.5), height_px - 1).astype(np.int64)
    area = (u[1] - u[0]) * (v[2] - v[0]) - (v[1] - v[0]) * (u[2] - u[0])
    live = np.flatnonzero((j1 >= j0) & (area != 0))
    u, v, i0, j0, area = u[:, live], v[:, live], i0[live], j0[live], area[live]
    cols = i1[live] - i0 + 1
    counts = cols * (j1[live] - j0 + 1)
    ends = np.cumsum(counts)
    mask = np.zeros(height_px * width_px, dtype=bool)
    start = 0
    while start < len(live):
        done = ends[start - 1] if start else 0
        stop = max(start + 1, int(np.searchsorted(ends, done + _PAIRS_PER_CHUNK, side="right")))
        n = counts[start:stop]
        tri = start + np.repeat(np.arange(stop - start), n)
        k = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        px, py = i0[tri] + k % cols[tri], j0[tri] + k // cols[tri]
        x, y, sign = px + 0.5, py + 0.5, np.sign(area[tri])
        inside = np.ones(len(tri), dtype=bool)
        for p, q in ((0, 1), (1, 2), (2, 0)):
            edge = (u[q, tri] - u[p, tri]) * (y - v[p, tri]) - (v[q, tri] - v[p, tri]) * (x - u[p, tri])
            inside &= edge * sign >= 0
        mask[(py * width_px + px)[inside]] = True
        start = stop
    return mask.reshape(height_px, width_px)


class RobotSelfFilter:
    """`mask(q, camera)`: (H, W) bool, the pixels of `camera`'s image that see the arm at joint positions `q`."""

    def __init__(self, margin_px: int = DEFAULT_MARGIN_PX) -> None:
        if not (isinstance(margin_px, int) and 0 <= margin_px <= 20):
            raise ValueError(f"self-filter margin {margin_px!r} px must be an integer in 0..20")
        self.margin_px = margin_px
        self.meshes = panda_meshes()
        self._data = self.meshes.model.createData()
        self._placements = pin.GeometryData(self.meshes.geometry)
        self._q = pin.neutral(self.meshes.model)
        self._q[self.meshes.q_index[7:]] = FINGER_OPEN_M
        self._closed = False
        self._cache: tuple[tuple, np.ndarray] | None = None

    def close(self) -> None:
        """End this filter's use (it holds no engine or file; a closed filter refuses further masks)."""
        self._closed = True

    def __enter__(self) -> RobotSelfFilter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def mask(self, q_rad: np.ndarray, camera: Camera) -> np.ndarray:
        """(H, W) bool of `camera`'s image: the arm at (7,) `q_rad` [rad], grown by `margin_px`. The last answer
        is kept: the arm stands at the same ready posture for every image the policy acts on."""
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(f"self-filter: the arm's joint positions must be 7 finite angles [rad], got {q_rad!r}")
        if self._closed:
            raise RuntimeError("self-filter used after close()")
        key = (tuple(np.round(q, 4)), camera.intrinsics, camera.T_world_cam.round(6).tobytes())
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1].copy()
        mask = self._draw(q, camera)
        if self.margin_px > 0 and mask.any():
            size = 2 * self.margin_px + 1
            mask = cv2.dilate(mask.astype(np.uint8), np.ones((size, size), np.uint8)).astype(bool)
        self._cache = (key, mask)
        return mask.copy()

    def _draw(self, q: np.ndarray, camera: Camera) -> np.ndarray:
        """(H, W) bool: the robot's meshes at arm posture `q`, seen by `camera` (parts nearer than its near plane
        left out, as a renderer clips them)."""
        m = self.meshes
        self._q[m.q_index[:7]] = q
        pin.forwardKinematics(m.model, self._data, self._q)
        pin.updateGeometryPlacements(m.model, self._data, m.geometry, self._placements)
        points = np.concatenate([v @ pose.rotation.T + pose.translation
                                 for v, pose in zip(m.vertices_m, self._placements.oMg)])
        uv, depth = camera.world_to_pixel(points)
        visible = m.triangles
        if depth.min() <= camera.near_m:
            visible = visible[(depth[visible] > camera.near_m).all(axis=1)]
        k = camera.intrinsics
        return fill_triangles(uv, visible, k.height_px, k.width_px)
