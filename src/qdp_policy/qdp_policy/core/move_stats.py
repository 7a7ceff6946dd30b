"""What an evaluation's moves did, from its episodes.csv and moves.csv: places, gains, what the executor saw, and the
first moves two evaluations share (qdp_compare --moves and --executor).
"""

from __future__ import annotations

import numpy as np

from qdp_common.workspace import Workspace
from qdp_policy.core.episodes import Episode
from qdp_policy.core.stats import standard_error


class MissingActions(ValueError):
    """An evaluation written before episodes.csv recorded the actions."""


def moves(episodes: list[Episode], short_m: float = 0.10, workspace: Workspace | None = None,
          edge_m: float = 0.02) -> dict:
    """What the interactions did: short places, median distance, gains, distinct place points, places within
    `edge_m` of `workspace`'s edge (default: the default Workspace) and the busiest place point (1 cm grid)."""
    workspace = workspace if workspace is not None else Workspace()
    dist, gain, place_xy = [], [], []
    for e in episodes:
        if e.actions is None:
            raise MissingActions(f"{e.method} cloth {e.index} has no recorded actions (an evaluation from before "
                                 f"episodes.csv had the column): re-run it for --moves")
        n = min(len(e.actions), len(e.coverages) - 1)
        a = e.actions[:n]
        dist.extend(np.linalg.norm(a[:, 2:] - a[:, :2], axis=1))
        gain.extend(np.diff(e.coverages)[:n])
        place_xy.extend(a[:, 2:])
    dist, gain = np.array(dist), np.array(gain)
    if dist.size == 0:
        raise ValueError("no interactions to describe")
    short = dist < short_m
    place_xy = np.array(place_xy)
    edge = workspace.edge_distance_xy(place_xy[:, 0], place_xy[:, 1]) < edge_m
    points, counts = np.unique(np.round(place_xy, 2), axis=0, return_counts=True)
    busiest = int(np.argmax(counts))  # np.unique sorts the points: ties go to the smallest x, then y

    def mean_pp(sel: np.ndarray) -> float:
        return float(gain[sel].mean() * 100) if sel.any() else float("nan")

    return {"interactions": int(dist.size), "short": int(short.sum()), "median_m": float(np.median(dist)),
            "short_gain_pp": mean_pp(short), "long_gain_pp": mean_pp(~short), "distinct_places": len(points),
            "edge": int(edge.sum()), "edge_gain_pp": mean_pp(edge),
            "busiest_place_m": (float(points[busiest, 0]), float(points[busiest, 1])),
            "busiest_count": int(counts[busiest])}


def executor_summary(rows: list[dict]) -> dict:
    """Grasps, grasp distance (median, p90), TCP error at the grasp, release error, tracking RMS (median) and max,
    aborted primitives, failed moves home and rejected goals over moves.csv rows."""
    if not rows:
        raise ValueError("no moves to describe")

    def values(key: str) -> np.ndarray:
        v = np.array([float(r[key]) for r in rows])
        return v[np.isfinite(v)]

    def stat(key: str, fn, q: float | None = None) -> float:
        v = values(key)
        return float("nan") if v.size == 0 else float(fn(v) if q is None else fn(v, q))

    return {"moves": len(rows), "grasps": sum(int(r["grasp"]) for r in rows),
            "grasp_median_m": stat("grasp_distance_m", np.median),
            "grasp_p90_m": stat("grasp_distance_m", np.percentile, 90),
            "tcp_error_median_m": stat("grasp_tcp_error_m", np.median),
            "release_median_m": stat("release_error_m", np.median),
            "tracking_rms_median_m": stat("tracking_rms_m", np.median),
            "tracking_max_m": stat("tracking_max_m", np.max),
            "aborted": sum(bool(r["failure"]) for r in rows), "home_failed": sum(bool(r["home_failure"]) for r in rows),
            "rejected": sum(bool(r["rejected"]) for r in rows)}


def first_moves(base: list[Episode], other: list[Episode], tolerance_m: float = 1e-3) -> dict:
    """Over the cloths where `other`'s first move is `base`'s (pick and place within `tolerance_m`; the parameter
    is not in episodes' actions, so the same policy is assumed), base - other in that move's coverage gain."""
    b = {(e.cloth_set, e.index): e for e in base}
    cloths, diffs = 0, []
    for e in other:
        be = b.get((e.cloth_set, e.index))
        if be is None:
            continue
        cloths += 1
        if (be.actions is not None and e.actions is not None and len(be.actions) and len(e.actions)
                and np.abs(be.actions[0] - e.actions[0]).max() <= tolerance_m):
            diffs.append((be.coverages[1] - be.coverages[0]) - (e.coverages[1] - e.coverages[0]))
    d = np.array(diffs)
    return {"cloths": cloths, "same": len(diffs), "diff_mean": float(d.mean()) if d.size else float("nan"),
            "diff_se": standard_error(d) if d.size else float("nan"), "base_better": int((d > 0).sum())}
