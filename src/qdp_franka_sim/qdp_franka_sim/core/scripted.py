"""A fixed, hand-written pick-and-place rule: a baseline and the fixed rule of the parameter sweeps."""

from __future__ import annotations

import numpy as np

from qdp_franka_sim.core.world import ClothWorld


def scripted_corner_action(world: ClothWorld) -> tuple[np.ndarray, np.ndarray]:
    """(pick, place) [m]: the corner farthest from where it lies when the cloth is flat at the workspace centre."""
    assert world.grid is not None
    verts = world.vertices()
    flat = world.grid.vertices
    ws = world.config.workspace
    centre = np.array(ws.centre_xy_m)
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for vid in world.grid.corner_ids:
        pick = verts[vid].copy()
        place = np.array([*ws.clip_xy(*(centre + flat[vid, :2])), 0.0])
        gap = float(np.linalg.norm(place[:2] - pick[:2]))
        if ws.violation(np.array([pick[0], pick[1], 0.0])) is None and (best is None or gap > best[0]):
            best = (gap, pick, place)
    if best is None:  # no corner reachable: pull the highest point outward instead
        vid = int(np.argmax(verts[:, 2]))
        return verts[vid].copy(), np.array([*centre, 0.0])
    return best[1], best[2]
