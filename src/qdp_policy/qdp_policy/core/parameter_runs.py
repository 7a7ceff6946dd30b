"""One primitive run per parameter value from a start rebuilt anew each time: the pieces the parameter benches
share (bench/parameter_sensitivity.py, bench/adaptation_headroom.py).

A start is rebuilt in the same world from its seed before every run (`same_start` checks that it is the same,
bit for bit), so the runs of one start differ only in the goal. Starts built in the world (crumpled, or folded
by `fold_fresh`) keep the cloth's flat rest shape; a state laid in with `ClothWorld.set_vertices` would keep its
folds as rest shape and unfold less.
"""

from __future__ import annotations

import numpy as np

from qdp_franka_sim.core.config import ClothParams, ClothRanges
from qdp_franka_sim.core.gripper import FastGripper
from qdp_franka_sim.core.tasks import CrumpleFailed, out_of_reach
from qdp_franka_sim.core.world import ClothExplodedError, ClothWorld
from qdp_primitives.core.primitives import PrimitiveGoal

MVP_PARAMETERS: dict[str, dict[str, float]] = {"pick_and_place": {"lift_height_m": 0.2, "duration_s": 10.0},
                                               "drag": {"duration_s": 10.0}, "dynamic": {"mid_speed_mps": 0.1}}
"""Each primitive's parameters where a sweep does not set them: the paper's MVP values (t = 10 s, h = 0.2 m)."""

FOLD_LIFT_M = 0.12
"""How high the folding grasp carries its corner over the cloth [m]."""
FOLD_SPEED_MPS = 0.2
FOLD_RELEASE_HEIGHT_M = 0.02
FOLD_SETTLE_S = 1.5
FOLD_REACH_MARGIN_M = 0.03
"""The folded corner is laid this far inside the workspace at least, so a fixed rule can pick it up again [m]."""
FOLD_KINDS = ("diagonal", "half")
"""diagonal: a corner towards the opposite one; half: a corner towards its neighbour along the longer edge."""


def make_goal(primitive: str, name: str, value: float, pick: np.ndarray, place: np.ndarray) -> PrimitiveGoal:
    """`primitive` from `pick` to `place` with `name` = `value` and its other parameters at MVP_PARAMETERS'."""
    if primitive not in MVP_PARAMETERS or name not in MVP_PARAMETERS[primitive]:
        raise ValueError(f"{primitive}.{name} is not a swept parameter; allowed: "
                         f"{[f'{p}.{n}' for p, d in MVP_PARAMETERS.items() for n in d]}")
    params = {**MVP_PARAMETERS[primitive], name: value}
    return PrimitiveGoal(primitive, pick, place, **params)


class StartChanged(RuntimeError):
    """A start rebuilt from its seed differs from its first build: the runs would not share a start."""


def same_start(world: ClothWorld, first: np.ndarray | None, label: str) -> np.ndarray:
    """The world's (V, 3) vertices, checked equal to `first` (the start's first build; None: this is it)."""
    vertices = world.vertices()
    if first is not None and not np.array_equal(vertices, first):
        worst = float(np.abs(vertices - first).max())
        raise StartChanged(f"{label}: rebuilt from its seed the start differs from its first build by up to "
                           f"{worst:.2e} m (coverage {world.coverage():.4f})")
    return vertices


def fold(world: ClothWorld, gripper: FastGripper, kind: str, corner: int) -> None:
    """Carry corner `corner` (0-3, of `world.grid.corner_ids`) of the flat cloth over the cloth and lay it down
    towards the opposite corner (`diagonal`) or its neighbour along the longer edge (`half`), as far as keeps it
    FOLD_REACH_MARGIN_M inside the workspace, then let go and let it settle."""
    if kind not in FOLD_KINDS:
        raise ValueError(f"fold kind {kind!r} is unknown; allowed: {list(FOLD_KINDS)}")
    grid, ws = world.grid, world.config.workspace
    assert grid is not None and world.cloth_params is not None
    ids = grid.corner_ids  # (row 0, col 0), (0, n-1), (n-1, 0), (n-1, n-1): x along cols, y along rows
    vid = ids[corner]
    if kind == "diagonal":
        target_id = ids[3 - corner]
    else:  # the neighbour across the longer edge's length
        along_x = world.cloth_params.width_m >= world.cloth_params.length_m
        target_id = ids[corner ^ 1] if along_x else ids[corner ^ 2]
    vertices = world.vertices()
    start, target = vertices[vid].copy(), vertices[target_id].copy()
    inner = (ws.x_min_m + FOLD_REACH_MARGIN_M, ws.x_max_m - FOLD_REACH_MARGIN_M,
             ws.y_abs_max_m - FOLD_REACH_MARGIN_M)
    fraction = 1.0
    for f in np.linspace(1.0, 0.3, 36):  # the farthest point of the way that lies within reach
        x, y = start[:2] + f * (target[:2] - start[:2])
        fraction = float(f)
        if inner[0] <= x <= inner[1] and abs(y) <= inner[2] and np.hypot(x, y) <= ws.max_reach_m - FOLD_REACH_MARGIN_M:
            break
    drop = start[:2] + fraction * (target[:2] - start[:2])
    gripper.move(start)
    gripper.attach(vid)
    gripper.travel(np.array([start[0], start[1], FOLD_LIFT_M]), FOLD_SPEED_MPS)
    gripper.travel(np.array([drop[0], drop[1], FOLD_LIFT_M]), FOLD_SPEED_MPS)
    gripper.travel(np.array([drop[0], drop[1], FOLD_RELEASE_HEIGHT_M]), FOLD_SPEED_MPS)
    gripper.release()
    world.run_for(FOLD_SETTLE_S)


def fold_fresh(world: ClothWorld, rng: np.random.Generator, ranges: ClothRanges, kind: str,
               max_redraws: int = 10, time_step_s: float | None = None) -> ClothParams:
    """Draw a cloth from `ranges` with `rng`, build it flat in `world` and fold one corner (drawn with `rng`) in
    the world (`fold`, before the arm is added, at the physics step `time_step_s`, default the world's own), so
    its rest shape stays flat. A cloth that explodes or ends out of reach is replaced by the next draw, up to
    `max_redraws` times (CrumpleFailed after). Returns the cloth."""
    for _attempt in range(max_redraws + 1):
        cloth = ranges.sample(rng)
        corner = int(rng.integers(0, 4))

        def prepare(w: ClothWorld, corner: int = corner) -> None:
            fold(w, FastGripper(w, np.array([*w.config.workspace.centre_xy_m, 0.3])), kind, corner)

        try:
            world.reset(cloth, prepare=prepare, prepare_time_step_s=time_step_s)
            problem = out_of_reach(world)
        except ClothExplodedError as exc:
            problem = str(exc)
        if problem is None:
            return cloth
    raise CrumpleFailed(f"{max_redraws + 1} cloths in a row failed to fold within reach; check the cloth ranges")
