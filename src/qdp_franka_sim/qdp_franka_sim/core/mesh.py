"""The cloth mesh: a rectangular N x N vertex grid, vertex id = row * N + col.

Rows run along world y (length), columns along world x (width). PyBullet keeps this vertex order in
`getMeshData(..., flags=MESH_DATA_SIMULATION_MESH)`, so ids are stable for grasping and task files.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class ClothGrid:
    """Flat rest geometry of the cloth, centred at the origin of its own frame."""

    n: int
    """Vertices per edge."""
    width_m: float
    """Extent along x [m]."""
    length_m: float
    """Extent along y [m]."""

    @property
    def vertices(self) -> np.ndarray:
        """(n*n, 3) float64 flat rest positions [m], z = 0."""
        xs = np.linspace(-self.width_m / 2, self.width_m / 2, self.n)
        ys = np.linspace(-self.length_m / 2, self.length_m / 2, self.n)
        gx, gy = np.meshgrid(xs, ys)  # (row = y, col = x)
        return np.stack([gx.ravel(), gy.ravel(), np.zeros(self.n * self.n)], axis=1)

    @property
    def faces(self) -> np.ndarray:
        """(2 (n-1)^2, 3) int64 triangles, counter-clockwise seen from +z."""
        n = self.n
        r, c = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
        a = (r * n + c).ravel()
        b, d = a + 1, a + n
        e = d + 1
        return np.concatenate([np.stack([a, b, e], 1), np.stack([a, e, d], 1)]).astype(np.int64)

    @property
    def corner_ids(self) -> tuple[int, int, int, int]:
        """Vertex ids of the four corners."""
        n = self.n
        return (0, n - 1, n * (n - 1), n * n - 1)

    def vertex_id(self, row: int, col: int) -> int:
        """Id of the vertex at (row, col)."""
        if not (0 <= row < self.n and 0 <= col < self.n):
            raise IndexError(f"vertex ({row}, {col}) outside the {self.n} x {self.n} grid")
        return row * self.n + col

    def write_obj(self, path: Path) -> Path:
        """Write the flat grid as a Wavefront OBJ with texture coordinates; return the path."""
        v = self.vertices
        n = self.n
        uv = np.stack(np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n)), -1).reshape(-1, 2)
        lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v]
        lines += [f"vt {s:.6f} {t:.6f}" for s, t in uv]
        lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in self.faces]
        path.write_text("\n".join(lines) + "\n")
        return path
