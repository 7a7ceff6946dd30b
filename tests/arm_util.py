"""The arm as the tests and benches set it up in-process: the impedance controller and a cloth world with the
simulated Panda at the controller's 1 kHz. Tests import it by name (tests/ is on their path); a bench adds tests/
to its path first."""

from __future__ import annotations

import dataclasses

import numpy as np

from qdp_franka_sim.core.config import ClothParams, SimConfig
from qdp_franka_sim.core.world import ClothWorld
from qdp_primitives.core.executor import ARM_TIME_STEP_S
from qdp_primitives.core.impedance import CartesianImpedanceController, ImpedanceConfig


def impedance_controller(q: np.ndarray | None = None, dt_s: float = ARM_TIME_STEP_S,
                         config: ImpedanceConfig | None = None, **overrides: object) -> CartesianImpedanceController:
    """The controller with `config` (default ImpedanceConfig()) and `overrides` of its fields, stepping every
    `dt_s`; reset at joint posture `q` (7,) [rad] where one is given."""
    config = dataclasses.replace(config or ImpedanceConfig(), **overrides)  # type: ignore[arg-type]
    controller = CartesianImpedanceController(config, dt_s)
    if q is not None:
        controller.reset(q)
    return controller


def arm_sim_config(grid_per_edge: int, base: SimConfig | None = None,
                   time_step_s: float = ARM_TIME_STEP_S) -> SimConfig:
    """`base` (default SimConfig()) with the arm, a `grid_per_edge`^2 cloth and a physics step of `time_step_s`
    (default the controller's 1 ms)."""
    base = base or SimConfig()
    physics = dataclasses.replace(base.physics, grid_per_edge=grid_per_edge, time_step_s=time_step_s)
    return dataclasses.replace(base, with_arm=True, physics=physics)


def arm_world(grid_per_edge: int = 4, cloth: ClothParams | None = None, base: SimConfig | None = None,
              time_step_s: float = ARM_TIME_STEP_S) -> ClothWorld:
    """A ClothWorld of arm_sim_config(...), reset with `cloth` where one is given (close it, or use it as a context
    manager)."""
    world = ClothWorld(arm_sim_config(grid_per_edge, base, time_step_s))
    if cloth is not None:
        world.reset(cloth)
    return world

