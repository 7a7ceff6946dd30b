"""Air drag on the cloth's faces, which PyBullet's deformable world does not model.

Real cloth is light for its area, so air shapes how it moves: a flat napkin released from 0.3 m falls at
well under free-fall speed, and a fast arc lets the free part of the cloth trail and spread. PyBullet's
deformable world applies no aerodynamic force to soft bodies (btSoftBody's drag and lift coefficients are
used only by the classic soft-body world), and `applyExternalForce` on a soft body does nothing (measured).
What the engine does allow is two-way anchoring of cloth nodes to rigid bodies (`createSoftBodyAnchor`),
and rigid bodies do take external forces. So each cloth node is anchored to a small collision-free
*carrier* body, which holds `carrier_mass_fraction` of the node's mass (the cloth is loaded with the rest,
so its total mass and weight stay the same), and the drag of the faces around a node is applied to its
carrier before every physics step.

The drag of one face, with the air at rest, is the flat-plate model used for cloth in graphics and in
FleX/SoftGym (a quadratic drag per triangle, split into the normal and the tangential component of the
face's velocity v):

    F = -1/2 rho A ( C_n (v.n)|v.n| n + C_t |v_t| v_t ),    v_t = v - (v.n) n

with A the face area and n its unit normal; the sign of n does not matter (two-sided). Each node takes a
third of the force of every face it belongs to. Node velocities come from the positions of consecutive
steps (the deformable solver's symplectic Euler makes x_{k+1} - x_k = dt v_{k+1} exactly, except where
contacts project positions).

Limits (measured, bench/parameter_sensitivity.py and tests/test_aero.py): the anchored carriers leave the
cloth's springs acting on the node's own share of the mass, and cloths whose nodes keep less than
`MIN_NODE_MASS_KG` were flung sideways by the anchors (a 16 x 16 grid of a 0.15 kg cloth at dt 2 ms: 5.3e-4 kg
per node failed, 12 x 12: 9.4e-4 kg passed; see SimConfig's check). Carriers in maximal coordinates blew the
cloth up within 0.05 s, and moving an anchored carrier after resetMeshData made the anchors fling the cloth
at 100 m/s: carriers are multibodies, made anew wherever the cloth is placed. The per-step cost on the
12 x 12 training cloth is about 1 ms (the anchors in PyBullet's solver) plus 0.3 ms here, about twice the
step without air; the drag is therefore off unless `aero.enabled`.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from qdp_franka_sim.core.config import AeroConfig


def face_drag_forces(vertices_m: np.ndarray, velocities_mps: np.ndarray, faces: np.ndarray,
                     config: AeroConfig) -> np.ndarray:
    """(V, 3) drag force on each node [N] of a cloth at (V, 3) positions moving at (V, 3) velocities."""
    x0, x1, x2 = (vertices_m[faces[:, k]] for k in range(3))
    cross = np.cross(x1 - x0, x2 - x0)
    twice_area = np.linalg.norm(cross, axis=1)
    ok = twice_area > 1e-12
    normal = np.zeros_like(cross)
    normal[ok] = cross[ok] / twice_area[ok, None]
    area = 0.5 * twice_area
    v_face = velocities_mps[faces].mean(axis=1)
    v_n = np.einsum("ij,ij->i", v_face, normal)
    v_t = v_face - v_n[:, None] * normal
    half_rho_a = 0.5 * config.air_density_kg_m3 * area
    force_face = -half_rho_a[:, None] * (config.normal_drag_coefficient * (v_n * np.abs(v_n))[:, None] * normal
                                         + config.tangential_drag_coefficient
                                         * np.linalg.norm(v_t, axis=1)[:, None] * v_t)
    share = np.repeat(force_face / 3.0, 3, axis=0)  # face i's share for its nodes faces[i, 0..2]
    nodes = faces.reshape(-1)
    n = len(vertices_m)
    return np.stack([np.bincount(nodes, weights=share[:, k], minlength=n) for k in range(3)], axis=1)


class AeroDrag:
    """Carrier bodies anchored to the cloth's nodes and the drag applied to them each step."""

    def __init__(self, client: int, cloth_id: int, faces: np.ndarray, vertices_m: np.ndarray,
                 cloth_mass_kg: float, config: AeroConfig) -> None:
        self.client = client
        self.faces = faces
        self.config = config
        self.cloth_id = cloth_id
        self.carrier_kg = config.carrier_mass_fraction * cloth_mass_kg / len(vertices_m)
        self.carriers: list[int] = []
        self.anchors: list[int] = []
        self._previous: np.ndarray | None = None
        self._attach(vertices_m)

    def _attach(self, vertices_m: np.ndarray) -> None:
        for i, p in enumerate(vertices_m):
            body = pb.createMultiBody(baseMass=self.carrier_kg, baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1,
                                      basePosition=p.tolist(), physicsClientId=self.client)
            self.anchors.append(pb.createSoftBodyAnchor(self.cloth_id, i, body, -1, physicsClientId=self.client))
            self.carriers.append(body)

    def teleport(self, vertices_m: np.ndarray) -> None:
        """The cloth was placed at `vertices_m` at rest: move the carriers with it and forget the velocity."""
        for anchor in self.anchors:
            pb.removeConstraint(anchor, physicsClientId=self.client)
        for body in self.carriers:
            pb.removeBody(body, physicsClientId=self.client)
        self.anchors, self.carriers = [], []
        self._attach(vertices_m)
        self._previous = None

    def apply(self, vertices_m: np.ndarray, dt_s: float) -> float:
        """Apply the drag for the cloth at `vertices_m` now (called once before each physics step).

        Returns the fastest node's speed [m/s] (0 on the first step after a placement), for the explosion guard.
        """
        if self._previous is None:
            self._previous = vertices_m
            return 0.0
        velocities = (vertices_m - self._previous) / dt_s
        self._previous = vertices_m
        forces = face_drag_forces(vertices_m, velocities, self.faces, self.config)
        for body, f, p in zip(self.carriers, forces.tolist(), vertices_m.tolist()):
            pb.applyExternalForce(body, -1, f, p, pb.WORLD_FRAME, physicsClientId=self.client)
        return float(np.sqrt((velocities**2).sum(axis=1).max()))
