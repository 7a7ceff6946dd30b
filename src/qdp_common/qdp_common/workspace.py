"""The robot's workspace: the one place that holds its bounds.

Frames: `world` is the Panda's base frame, z up, with the table top at z = 0. Points are the tool
centre point (between the fingertips, `panda_hand_tcp`), in metres.

The authors' real workspace was x 0.30-0.72 m, y within 0.35 m of the base axis and z 0.105-0.5 m for
the hand flange; the TCP sits 0.1034 m below the flange when the hand points down, so the TCP may go
down to the table top (z = 0.0, plus a small clearance) and up to 0.5 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qdp_common.fields import bounded, check_bounds

PANDA_REACH_M = 0.855
"""The Panda's reach from its base axis [m]: no workspace bound lies beyond it."""


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned box of allowed TCP positions in the world frame [m]."""

    x_min_m: float = bounded(0.30, 0.0, PANDA_REACH_M, rule="above 0 and below x_max_m")
    """Nearest reach in front of the base [m]."""
    x_max_m: float = bounded(0.72, 0.0, PANDA_REACH_M, rule="above x_min_m")
    """Farthest reach in front of the base [m]."""
    y_abs_max_m: float = bounded(0.35, 0.0, PANDA_REACH_M, rule="above 0")
    """Largest lateral offset from the base axis, either side [m]."""
    z_min_m: float = bounded(0.0, 0.0, 0.9, rule="below z_max_m")
    """Lowest TCP height: the table top [m]."""
    z_max_m: float = bounded(0.5, 0.0, 0.9, rule="above z_min_m")
    """Highest TCP height [m]."""
    max_reach_m: float = bounded(0.78, 0.0, PANDA_REACH_M, rule="above x_min_m")
    """Largest horizontal distance of the TCP from the base's z axis [m]. The box's far corners (0.72, +-0.35)
    are 0.80 m out, beyond the Panda's reach with the hand pointing down at table height: a place there
    stalled the TCP 2 mm short and pulled the elbow through its singularity (measured: 0.79 m reaches)."""

    def __post_init__(self) -> None:
        check_bounds(self, "workspace.")
        if not 0.0 < self.x_min_m < self.x_max_m:
            raise ValueError(f"workspace x range [{self.x_min_m}, {self.x_max_m}] m must satisfy 0 < x_min < x_max")
        if not 0.0 < self.y_abs_max_m:
            raise ValueError(f"workspace.y_abs_max_m = {self.y_abs_max_m} must be above 0 m")
        if not self.x_min_m < self.max_reach_m:
            raise ValueError(f"workspace.max_reach_m = {self.max_reach_m} must be above x_min_m = {self.x_min_m} m")
        if not self.z_min_m < self.z_max_m:
            raise ValueError(f"workspace z range [{self.z_min_m}, {self.z_max_m}] m must satisfy z_min < z_max")

    @property
    def centre_xy_m(self) -> tuple[float, float]:
        """Centre of the workspace on the table [m]."""
        return (0.5 * (self.x_min_m + self.x_max_m), 0.0)

    def contains(self, point_m: np.ndarray, tol_m: float = 1e-9) -> bool:
        """True if the (3,) point [m] is finite and inside the box (inclusive, with `tol_m` slack)."""
        return self.violation(point_m, tol_m) is None

    def violation(self, point_m: np.ndarray, tol_m: float = 1e-6) -> str | None:
        """None if the point is allowed (with `tol_m` slack for rounding), else which bound it breaks."""
        p = np.asarray(point_m, dtype=float)
        if p.shape != (3,):
            return f"expected a 3-vector [m], got shape {p.shape}"
        if not np.all(np.isfinite(p)):
            return f"point {p.tolist()} is not finite"
        t = tol_m
        checks = (
            (self.x_min_m - t <= p[0] <= self.x_max_m + t,
             f"x = {p[0]:.3f} m outside [{self.x_min_m}, {self.x_max_m}]"),
            (abs(p[1]) <= self.y_abs_max_m + t, f"|y| = {abs(p[1]):.3f} m above {self.y_abs_max_m}"),
            (self.z_min_m - t <= p[2] <= self.z_max_m + t,
             f"z = {p[2]:.3f} m outside [{self.z_min_m}, {self.z_max_m}]"),
            (math.hypot(p[0], p[1]) <= self.max_reach_m + t,
             f"{math.hypot(p[0], p[1]):.3f} m from the base axis, beyond max_reach_m = {self.max_reach_m}"),
        )
        broken = [msg for ok, msg in checks if not ok]
        return "; ".join(broken) + " (workspace)" if broken else None

    def reachable_xy(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Elementwise: is the table point (x, y) [m] inside the box's x/y bounds and within reach."""
        x, y = np.asarray(x_m, float), np.asarray(y_m, float)
        return ((x >= self.x_min_m) & (x <= self.x_max_m) & (np.abs(y) <= self.y_abs_max_m)
                & (np.hypot(x, y) <= self.max_reach_m))

    def edge_distance_xy(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Elementwise distance [m] of the table point (x, y) from the edge of the reachable region (the box's
        x/y bounds cut by the reach circle), negative outside it. Inside, it is exact: the distance to the
        complement of an intersection is the least distance to the complement of each of its sets (the four
        half-planes and the disc). Outside, only the sign is."""
        x, y = np.asarray(x_m, float), np.asarray(y_m, float)
        return np.minimum.reduce([x - self.x_min_m, self.x_max_m - x, self.y_abs_max_m - np.abs(y),
                                  self.max_reach_m - np.hypot(x, y)])

    def clip_xy(self, x_m: float, y_m: float) -> tuple[float, float]:
        """The allowed table point nearest-ish to (x, y) [m]: clipped to the box, then pulled in to the reach."""
        x = float(np.clip(x_m, self.x_min_m, self.x_max_m))
        y = float(np.clip(y_m, -self.y_abs_max_m, self.y_abs_max_m))
        r = math.hypot(x, y)
        if r > self.max_reach_m:
            x, y = x * self.max_reach_m / r, y * self.max_reach_m / r
        return x, y
