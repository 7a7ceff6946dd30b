"""The simulated table, cloth and (optionally) Panda in one PyBullet client, with the explosion guard.

PyBullet's deformable world (`RESET_USE_DEFORMABLE_WORLD`) is used: it takes the cloth's stiffness,
damping and friction from the config (the classic soft-body world ignores them and let dropped cloth
tunnel through the table when measured; see bench/sim_speed.py). The table is a static box whose top is
the plane z = 0, built with maximal coordinates (cheaper cloth contacts than a multibody box).
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pybullet as pb

from qdp_common.core.camera import Camera
from qdp_common.core.coverage import coverage_from_vertices
from qdp_franka_sim.core.aero import AeroDrag
from qdp_franka_sim.core.config import ClothParams, SimConfig
from qdp_franka_sim.core.mesh import ClothGrid
from qdp_franka_sim.core.panda import PandaBody

GRAVITY_MPS2 = 9.81
TABLE_HALF_EXTENTS_M = (0.8, 0.9, 0.025)
TABLE_CENTRE_XY_M = (0.6, 0.0)
TABLE_RGBA = (0.55, 0.45, 0.35, 1.0)
GUARD_MAX_STRETCH = 5.0
"""A structural edge (grid neighbours) longer than this many times the flat grid spacing means the cloth tore:
a grasp that pulls one node out of a sleeping cloth leaves one edge at 43 cm of 4 (10.6x) and the coverage at
1.168, with no error. Bullet's soft-body sleeping, which causes that, is disabled in `_load_cloth`; the check
stays for whatever else could tear the cloth."""


def max_edge_stretch(vertices_m: np.ndarray, grid: ClothGrid) -> float:
    """The longest structural edge (grid neighbours) of (V, 3) cloth vertices over the flat grid spacing."""
    g = np.asarray(vertices_m).reshape(grid.n, grid.n, 3)  # (row = y, col = x)
    along_x = np.linalg.norm(g[:, 1:] - g[:, :-1], axis=-1).max() / (grid.width_m / (grid.n - 1))
    along_y = np.linalg.norm(g[1:] - g[:-1], axis=-1).max() / (grid.length_m / (grid.n - 1))
    return float(max(along_x, along_y))


class ClothExplodedError(RuntimeError):
    """The cloth simulation became unstable; the episode must end (the message says how)."""


@dataclass(frozen=True)
class RenderResult:
    """One top-down render: (H, W, 3) uint8 RGB, (H, W) float32 depth [m], (H, W) bool cloth mask."""

    rgb: np.ndarray
    depth_m: np.ndarray
    cloth_mask: np.ndarray


def render_tiny(client: int, camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render a PyBullet client from `camera` with the CPU renderer: (H, W, 4) uint8 RGBA, (H, W) float32
    depth [m] (optical z), (H, W) int segmentation (body id, -1 for none)."""
    k = camera.intrinsics
    # TinyRenderer samples pixel (i, j) at image point (i, j + 1), not at its centre (i + 0.5, j + 0.5):
    # shift the principal point half a pixel so the image lines up with the camera model.
    gl = camera.with_intrinsics(replace(k, cx_px=k.cx_px - 0.5, cy_px=k.cy_px + 0.5))
    _, _, rgba, zbuf, seg = pb.getCameraImage(
        k.width_px, k.height_px, viewMatrix=gl.view_matrix_gl(), projectionMatrix=gl.projection_matrix_gl(),
        renderer=pb.ER_TINY_RENDERER, shadow=0, physicsClientId=client,
    )
    rgba = np.asarray(rgba, dtype=np.uint8).reshape(k.height_px, k.width_px, 4)
    depth = camera.depth_from_buffer(np.asarray(zbuf).reshape(k.height_px, k.width_px))
    return rgba, depth, np.asarray(seg).reshape(k.height_px, k.width_px)


class ClothWorld:
    """Owns a PyBullet client. `reset` builds table, cloth and arm anew: same inputs, same episode."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.client = pb.connect(pb.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix="qdp_cloth_")
        self.cloth_params: ClothParams | None = None
        self.grid: ClothGrid | None = None
        self.cloth_id = -1
        self.table_id = -1
        self.panda: PandaBody | None = None
        self.step_count = 0
        self._faces: np.ndarray | None = None
        self.aero: AeroDrag | None = None

    # --- lifecycle -------------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect the client and delete temporary meshes."""
        if self.client >= 0:
            pb.disconnect(self.client)
            self.client = -1
        self._tmp.cleanup()

    def __enter__(self) -> ClothWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def reset(self, cloth: ClothParams, vertices_m: np.ndarray | None = None,
              prepare: Callable[[ClothWorld], None] | None = None, prepare_time_step_s: float | None = None) -> None:
        """Rebuild the world with `cloth` laid flat at the workspace centre, or at `vertices_m` (V, 3).

        `prepare(world)` runs once the cloth is built and before the arm is added (e.g. crumpling it), with the
        physics step `prepare_time_step_s` (default: the world's own), so a world with the arm can start from
        the same crumpled cloth as one without. Prefer it to `vertices_m` for a crumpled start: a cloth laid in
        at given positions takes them as its springs' rest shape (see `set_vertices`); a prepared cloth keeps
        its flat rest shape. Sim time (`time_s`) starts after the preparation."""
        phys = self.config.physics
        pb.resetSimulation(pb.RESET_USE_DEFORMABLE_WORLD, physicsClientId=self.client)
        self.panda = None  # the last episode's arm is gone with the rest; `prepare` runs without one
        pb.setGravity(0, 0, -GRAVITY_MPS2, physicsClientId=self.client)
        pb.setTimeStep(phys.time_step_s, physicsClientId=self.client)
        self.step_count = 0
        self._build_table()
        self.cloth_params = cloth
        self.grid = ClothGrid(phys.grid_per_edge, cloth.width_m, cloth.length_m)
        self._faces = self.grid.faces
        self.cloth_id = self._load_cloth(cloth, self.grid)
        self.aero = None
        if vertices_m is not None:
            self.set_vertices(vertices_m)
        if self.config.aero.enabled:  # after the placement: the carriers are anchored where the nodes are
            self.aero = AeroDrag(self.client, self.cloth_id, self._faces, self.vertices(), cloth.mass_kg,
                                 self.config.aero)
        # PyBullet's renderer draws a soft body from its node positions only after a step. The arm comes
        # after that step, so it starts at rest rather than with the velocity of one unpowered step.
        if prepare is None:
            self.step(1)
        else:
            self._prepare(prepare, prepare_time_step_s)  # that first step too, at the preparation's time step
        self.panda = PandaBody(self.client) if self.config.with_arm else None
        if self.panda is not None:
            # The grasp is an anchor at the TCP, between the fingertips: the hand's collision shapes would
            # enclose the held cloth and, on release, kick it (measured: a folded corner flipped open again).
            for link in self.panda.hand_links:
                pb.setCollisionFilterPair(self.panda.body, self.cloth_id, link, -1, 0, physicsClientId=self.client)
            # The deformable world ignored that pair filter for the fingers (measured: after the release the
            # open fingers caught the corner just folded, lifted it 1.4 cm with the retreat and it flipped open
            # again; tests/test_primitives_executor.py). So the fingers take part in no collision at all; the
            # hand above them still meets the table.
            for link in self.panda.finger_joints:  # a finger joint's index is its link's
                pb.setCollisionFilterGroupMask(self.panda.body, link, 0, 0, physicsClientId=self.client)

    def _prepare(self, prepare: Callable[[ClothWorld], None], time_step_s: float | None) -> None:
        own, steps = self.config, self.step_count
        if time_step_s is not None and time_step_s != own.physics.time_step_s:
            if not (math.isfinite(time_step_s) and 0.0 < time_step_s <= 0.01):
                raise ValueError(f"preparation time step {time_step_s!r} s must be in (0, 0.01]")
            self.config = replace(own, physics=replace(own.physics, time_step_s=time_step_s))
            pb.setTimeStep(time_step_s, physicsClientId=self.client)
        try:
            self.step(1)
            prepare(self)
        finally:
            self.config = own
            pb.setTimeStep(own.physics.time_step_s, physicsClientId=self.client)
            self.step_count = steps + 1

    def _build_table(self) -> None:
        hx, hy, hz = TABLE_HALF_EXTENTS_M
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[hx, hy, hz], physicsClientId=self.client)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[hx, hy, hz], rgbaColor=TABLE_RGBA,
                                   physicsClientId=self.client)
        self.table_id = pb.createMultiBody(0, col, vis, [TABLE_CENTRE_XY_M[0], TABLE_CENTRE_XY_M[1], -hz],
                                           useMaximalCoordinates=True, physicsClientId=self.client)
        pb.changeDynamics(self.table_id, -1, lateralFriction=1.0, physicsClientId=self.client)

    def _load_cloth(self, cloth: ClothParams, grid: ClothGrid) -> int:
        phys = self.config.physics
        obj = Path(self._tmp.name) / f"cloth_{grid.n}_{grid.width_m:.5f}_{grid.length_m:.5f}.obj"
        if not obj.exists():
            grid.write_obj(obj)
        cx, cy = self.config.workspace.centre_xy_m
        aero = self.config.aero
        # With air drag, the carrier bodies anchored to the nodes hold part of the mass (see core.aero).
        mass_kg = cloth.mass_kg * (1.0 - aero.carrier_mass_fraction) if aero.enabled else cloth.mass_kg
        body = pb.loadSoftBody(
            str(obj), basePosition=[cx, cy, phys.collision_margin_m], baseOrientation=[0, 0, 0, 1],
            mass=mass_kg, useMassSpring=1, useBendingSprings=1, useNeoHookean=0,
            springElasticStiffness=cloth.stretch_stiffness, springDampingStiffness=cloth.damping,
            springBendingStiffness=cloth.bend_stiffness, useSelfCollision=int(phys.self_collision),
            frictionCoeff=cloth.friction, collisionMargin=phys.collision_margin_m, useFaceContact=0,
            physicsClientId=self.client,
        )
        if body < 0:
            raise RuntimeError(f"PyBullet could not load the cloth mesh {obj}")
        # Bullet puts a soft body to sleep once all its nodes have been slower than 4 cm/s for 2 s, and from then
        # on zeroes their velocities every step; nothing the arm does wakes it again, and an anchored node is
        # still moved by its anchor. A grasp then pulls one node out of a cloth that stays where it lay
        # (evaluation cloth 13 with the arm: an edge stretched 11x). At the arm's 1 ms step a
        # resting cloth falls asleep within seconds (its per-step gravity increment, g dt = 1 cm/s, is under
        # the threshold); at 2.5 ms and 4 ms it did not in the cases tried. The cloth we manipulate never sleeps.
        pb.changeDynamics(body, -1, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING, physicsClientId=self.client)
        # Crumpled cloth lies partly upside down and TinyRenderer culls back faces: draw both sides.
        pb.changeVisualShape(body, -1, rgbaColor=list(cloth.rgba), flags=pb.VISUAL_SHAPE_DOUBLE_SIDED,
                             physicsClientId=self.client)
        n_sim = pb.getMeshData(body, -1, flags=pb.MESH_DATA_SIMULATION_MESH, physicsClientId=self.client)[0]
        if n_sim != grid.n * grid.n:
            raise RuntimeError(f"PyBullet made {n_sim} cloth nodes from a {grid.n}^2 grid: vertex ids would not match")
        return body

    # --- state -----------------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        """Simulated time since the last reset [s]."""
        return self.step_count * self.config.physics.time_step_s

    @property
    def faces(self) -> np.ndarray:
        """(F, 3) int64 cloth triangles."""
        if self._faces is None:
            raise RuntimeError("no cloth loaded: call reset() first")
        return self._faces

    def vertices(self) -> np.ndarray:
        """(V, 3) float64 cloth vertex positions [m], vertex id = row * N + col."""
        data = pb.getMeshData(self.cloth_id, -1, flags=pb.MESH_DATA_SIMULATION_MESH, physicsClientId=self.client)
        return np.asarray(data[1], dtype=np.float64)

    def set_vertices(self, vertices_m: np.ndarray) -> None:
        """Place the cloth's vertices at (V, 3) positions [m] (zero velocity), e.g. from a task file.

        PyBullet's `resetMeshData` also makes these positions the springs' rest shape (measured: a cloth laid in
        squeezed to 70 % or stretched to 120 % stays so). A crumpled state laid in this way keeps its folds as
        its rest shape and unfolds less than the cloth it was taken from: the policy's first move gained
        +0.061 instead of +0.228 on evaluation cloth 1. For a crumpled start crumple the cloth in
        place (`reset(..., prepare=...)`, `qdp_franka_sim.core.tasks.crumple_fresh`)."""
        v = np.asarray(vertices_m, dtype=np.float64)
        expected = (self.config.physics.grid_per_edge**2, 3)
        if v.shape != expected:
            raise ValueError(f"cloth state has shape {v.shape}, expected {expected} for this grid")
        self._check_vertices(v, "restored state")
        pb.resetMeshData(self.cloth_id, vertices=v.tolist(), physicsClientId=self.client)
        if self.aero is not None:
            self.aero.teleport(v)

    def coverage(self) -> float:
        """Ground-truth coverage C(s)/C_max from the mesh (per-triangle raster)."""
        assert self.cloth_params is not None
        return coverage_from_vertices(self.vertices(), self.faces, self.cloth_params.flat_area_m2)

    # --- stepping and the guard ---------------------------------------------------------------------
    def step(self, n_steps: int = 1, before_step: Callable[[int], None] | None = None) -> None:
        """Advance `n_steps` physics steps; `before_step(i)` runs before each (to command grippers, torques).

        Raises ClothExplodedError when the cloth turns non-finite, runs away, tears (an edge beyond
        GUARD_MAX_STRETCH times its rest length), or a step takes too long.
        """
        phys = self.config.physics
        for i in range(n_steps):
            if before_step is not None:
                before_step(i)
            if self.aero is not None:
                speed = self.aero.apply(self.vertices(), phys.time_step_s)
                if speed > self.config.aero.guard_max_speed_mps:
                    raise ClothExplodedError(
                        f"a cloth node moved at {speed:.1f} m/s at t = {self.time_s:.3f} s, faster than "
                        f"aero.guard_max_speed_mps = {self.config.aero.guard_max_speed_mps} m/s: the cloth exploded"
                    )
            # CPU time of this thread, not wall time: on a loaded machine a healthy step can wait far longer
            # than the limit for a core (measured: 0.75 s wall under load 5 on 2 cores), an unstable one cannot
            # hide its cost.
            start = time.thread_time()
            pb.stepSimulation(physicsClientId=self.client)
            elapsed = time.thread_time() - start
            self.step_count += 1
            if elapsed > phys.guard_max_step_s:
                raise ClothExplodedError(
                    f"one physics step took {elapsed:.3f} s of CPU time (limit physics.guard_max_step_s = "
                    f"{phys.guard_max_step_s} s) at t = {self.time_s:.3f} s: the cloth is unstable"
                )
            if self.step_count % phys.guard_every_n_steps == 0:
                self._check_vertices(self.vertices(), f"t = {self.time_s:.3f} s")

    def run_for(self, duration_s: float, before_step: Callable[[int], None] | None = None) -> None:
        """Step for `duration_s` of simulated time."""
        self.step(max(1, round(duration_s / self.config.physics.time_step_s)), before_step)

    def _check_vertices(self, v: np.ndarray, when: str) -> None:
        limit = self.config.physics.guard_max_abs_m
        if not np.all(np.isfinite(v)):
            raise ClothExplodedError(f"cloth vertices became non-finite ({when}): the cloth exploded")
        worst = float(np.abs(v).max())
        if worst > limit:
            raise ClothExplodedError(
                f"a cloth vertex reached {worst:.2f} m from the origin ({when}), beyond physics.guard_max_abs_m = "
                f"{limit} m: the cloth exploded"
            )
        if self.grid is not None and len(v) == self.grid.n ** 2:
            stretch = max_edge_stretch(v, self.grid)
            if stretch > GUARD_MAX_STRETCH:
                raise ClothExplodedError(
                    f"a cloth edge is {stretch:.1f} times its rest length ({when}), beyond GUARD_MAX_STRETCH = "
                    f"{GUARD_MAX_STRETCH}: the cloth tore")
        lowest = int(np.argmin(v[:, 2]))
        x, y, z = v[lowest]
        if z < -2 * TABLE_HALF_EXTENTS_M[2]:
            hx, hy, _ = TABLE_HALF_EXTENTS_M
            cx, cy = TABLE_CENTRE_XY_M
            how = "fell through the table" if abs(x - cx) <= hx and abs(y - cy) <= hy else "fell off the table"
            raise ClothExplodedError(
                f"cloth vertex {lowest} is at z = {z:.3f} m, below the table ({when}): the cloth {how} at "
                f"x = {x:.2f} m, y = {y:.2f} m (table top x {cx - hx:.2f}..{cx + hx:.2f} m, "
                f"y {cy - hy:.2f}..{cy + hy:.2f} m)"
            )

    # --- rendering -------------------------------------------------------------------------------------
    def render(self, camera: Camera) -> RenderResult:
        """Render RGB, metric depth and the cloth mask with PyBullet's CPU renderer."""
        rgba, depth, seg = render_tiny(self.client, camera)
        return RenderResult(rgb=np.ascontiguousarray(rgba[..., :3]), depth_m=depth, cloth_mask=seg == self.cloth_id)
