"""Air drag on the cloth (qdp_franka_sim.core.aero): the face-force model and its effect in PyBullet."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from qdp_franka_sim.core.aero import face_drag_forces
from qdp_franka_sim.core.config import AeroConfig, ClothParams, PhysicsConfig, SimConfig
from qdp_franka_sim.core.mesh import ClothGrid
from qdp_franka_sim.core.world import GRAVITY_MPS2, ClothExplodedError, ClothWorld

AIR = AeroConfig(enabled=True)
DT_S = 0.0025
CLOTH = ClothParams(width_m=0.5, length_m=0.5, mass_kg=0.15, stretch_stiffness=100.0, bend_stiffness=0.1,
                    damping=0.02, friction=0.8)


def flat_plate() -> tuple[np.ndarray, np.ndarray]:
    """A 0.5 m x 0.5 m flat 6 x 6 cloth mesh 0.3 m up: (vertices, faces)."""
    grid = ClothGrid(6, 0.5, 0.5)
    return grid.vertices + [0.0, 0.0, 0.3], grid.faces


def test_broadside_drag_is_half_rho_cn_a_v_squared_and_opposes_the_motion() -> None:
    x, faces = flat_plate()
    v = np.tile([0.0, 0.0, -2.0], (len(x), 1))
    force = face_drag_forces(x, v, faces, AIR).sum(axis=0)
    expected = 0.5 * AIR.air_density_kg_m3 * AIR.normal_drag_coefficient * 0.25 * 4.0
    np.testing.assert_allclose(force, [0.0, 0.0, expected], rtol=1e-9, atol=1e-12)


def test_drag_is_two_sided_and_zero_at_rest() -> None:
    x, faces = flat_plate()
    v = np.tile([0.0, 0.0, 1.5], (len(x), 1))
    flipped = faces[:, ::-1]  # the same faces with their normals reversed
    np.testing.assert_allclose(face_drag_forces(x, v, faces, AIR), face_drag_forces(x, v, flipped, AIR), atol=1e-12)
    assert np.all(face_drag_forces(x, np.zeros_like(x), faces, AIR) == 0.0)


def test_motion_in_the_plane_feels_only_skin_friction() -> None:
    x, faces = flat_plate()
    v = np.tile([1.0, 0.0, 0.0], (len(x), 1))
    force = face_drag_forces(x, v, faces, AIR).sum(axis=0)
    expected = -0.5 * AIR.air_density_kg_m3 * AIR.tangential_drag_coefficient * 0.25 * 1.0
    np.testing.assert_allclose(force, [expected, 0.0, 0.0], rtol=1e-9, atol=1e-12)


def drop(aero: AeroConfig, duration_s: float = 0.3) -> tuple[float, float]:
    """Drop the flat cloth from 1 m for `duration_s`: (fall distance [m], final downward speed [m/s])."""
    config = SimConfig(physics=PhysicsConfig(grid_per_edge=12, time_step_s=DT_S), aero=aero)
    with ClothWorld(config) as world:
        world.reset(CLOTH)
        start = world.vertices()
        start[:, 2] += 1.0
        world.set_vertices(start)
        z = [world.vertices()[:, 2].mean()]
        world.run_for(duration_s - DT_S)
        z.append(world.vertices()[:, 2].mean())
        world.step(1)
        z.append(world.vertices()[:, 2].mean())
    return z[0] - z[-1], (z[-2] - z[-1]) / DT_S


def analytic_fall(cn: float, duration_s: float = 0.3) -> tuple[float, float]:
    """A flat plate of the cloth's areal density falling with quadratic drag (fine-step Euler)."""
    k = 0.5 * AIR.air_density_kg_m3 * cn / (CLOTH.mass_kg / CLOTH.flat_area_m2)
    v = z = 0.0
    h = 1e-5
    for _ in range(round(duration_s / h)):
        v += (GRAVITY_MPS2 - k * v * v) * h
        z += v * h
    return z, v


def test_in_vacuum_with_carriers_the_cloth_falls_freely() -> None:
    fall, speed = drop(dataclasses.replace(AIR, normal_drag_coefficient=0.0, tangential_drag_coefficient=0.0))
    z, v = analytic_fall(0.0)
    assert fall == pytest.approx(z, rel=0.01) and speed == pytest.approx(v, rel=0.02)


def test_a_falling_flat_cloth_follows_the_drag_ode() -> None:
    fall, speed = drop(AIR)
    z, v = analytic_fall(AIR.normal_drag_coefficient)
    vacuum_z, vacuum_v = analytic_fall(0.0)
    assert fall == pytest.approx(z, rel=0.02) and speed == pytest.approx(v, rel=0.04)
    assert vacuum_z - fall > 0.04 and vacuum_v - speed > 0.5  # the air made a difference that matters


def test_a_node_faster_than_the_guard_is_an_explosion() -> None:
    with pytest.raises(ClothExplodedError, match="guard_max_speed_mps"):
        drop(dataclasses.replace(AIR, guard_max_speed_mps=1.0))


def test_too_light_nodes_are_rejected_at_load_time() -> None:
    with pytest.raises(ValueError, match="per node"):
        SimConfig(physics=PhysicsConfig(grid_per_edge=16, time_step_s=0.002), aero=AIR)
    SimConfig(physics=PhysicsConfig(grid_per_edge=16, time_step_s=0.002))  # fine without the drag


@pytest.mark.parametrize("field, value", [("carrier_mass_fraction", 0.9), ("air_density_kg_m3", -1.0),
                                          ("normal_drag_coefficient", float("nan"))])
def test_bad_aero_values_name_the_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"aero.{field}"):
        AeroConfig(**{field: value})
