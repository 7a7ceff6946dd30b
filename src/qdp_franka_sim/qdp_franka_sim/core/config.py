"""Configuration of the simulated table, cloth and physics, with the paper's domain randomisation.

Every range is a `(low, high)` pair, sampled uniformly with a `numpy.random.Generator`. Stiffnesses are
PyBullet mass-spring coefficients: `stretch_stiffness` is the elastic stiffness of each structural and
shear spring [N/m] (on a square lattice this is also the sheet's 2-D stretch modulus, independent of the
grid resolution), `bend_stiffness` that of the bending springs [N/m], `damping` the spring damping [N s/m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from qdp_common.core.camera import CameraConfig
from qdp_common.core.robot import JointNaming
from qdp_common.workspace import Workspace

Range = tuple[float, float]

SIZE_PRESETS: dict[str, tuple[Range, Range]] = {
    # name: (width range [m], length range [m]); "normal" / "large" in the spirit of FlingBot's cloth sets,
    # the rest are the household cloth benchmark's objects used in the paper's real-world experiments.
    "normal": ((0.40, 0.65), (0.40, 0.65)),
    "large": ((0.65, 0.75), (0.65, 0.75)),
    "towel": ((0.30, 0.30), (0.50, 0.50)),
    "napkin": ((0.50, 0.50), (0.50, 0.50)),
    "chequered_rag": ((0.50, 0.50), (0.70, 0.70)),
}
"""Named cloth size sets: edge length ranges [m] for (width along x, length along y)."""

_SIZE_LIMITS_M = (0.1, 1.0)


def _check_range(name: str, value: Range, low: float, high: float) -> None:
    if len(value) != 2 or not all(math.isfinite(v) for v in value):
        raise ValueError(f"{name} = {value!r} must be a finite (low, high) pair")
    lo, hi = value
    if not (low <= lo <= hi <= high):
        raise ValueError(f"{name} = ({lo}, {hi}) must satisfy {low} <= low <= high <= {high}")


def _uniform(rng: np.random.Generator, value: Range) -> float:
    return float(rng.uniform(value[0], value[1])) if value[1] > value[0] else float(value[0])


@dataclass(frozen=True)
class ClothRanges:
    """Domain-randomisation ranges of the cloth. Sizes come from a named preset unless given explicitly."""

    size_preset: str = "normal"
    """One of SIZE_PRESETS; ignored where `width_m` and `length_m` are both given."""
    width_m: Range | None = None
    """Override of the preset's width range (along world x) [m]."""
    length_m: Range | None = None
    """Override of the preset's length range (along world y) [m]."""
    mass_kg: Range = (0.15, 0.30)
    """Total cloth mass [kg]."""
    stretch_stiffness: Range = (60.0, 100.0)
    """Structural/shear spring stiffness [N/m]. Below about 40 N/m the cloth is so stretchy that it soaks up the
    dynamics: the dynamic primitive's speed then hardly changes the outcome (bench/parameter_sensitivity.py)."""
    bend_stiffness: Range = (0.05, 0.3)
    """Bending spring stiffness [N/m]. Above about 0.3 N/m a folded flap of a 16^2 cloth springs back open
    (linear springs between second neighbours resist a fold far more than real cloth does)."""
    damping: Range = (0.01, 0.05)
    """Spring damping [N s/m]."""
    friction: Range = (0.5, 1.0)
    """Cloth-table Coulomb friction coefficient."""
    colour_hue: Range = (0.0, 1.0)
    """Hue range of the cloth colour, in [0, 1]."""
    colour_saturation: Range = (0.4, 0.9)
    """Saturation range of the cloth colour, in [0, 1]."""
    colour_value: Range = (0.5, 0.95)
    """Value (brightness) range of the cloth colour, in [0, 1]."""

    def __post_init__(self) -> None:
        if self.size_preset not in SIZE_PRESETS:
            raise ValueError(f"cloth.size_preset = {self.size_preset!r} is unknown; allowed: {sorted(SIZE_PRESETS)}")
        if (self.width_m is None) != (self.length_m is None):
            raise ValueError("cloth.width_m and cloth.length_m must be given together (or neither, to use the preset)")
        for name in ("width_m", "length_m"):
            if getattr(self, name) is not None:
                _check_range(f"cloth.{name}", getattr(self, name), *_SIZE_LIMITS_M)
        _check_range("cloth.mass_kg", self.mass_kg, 0.01, 2.0)
        _check_range("cloth.stretch_stiffness", self.stretch_stiffness, 1.0, 1000.0)
        _check_range("cloth.bend_stiffness", self.bend_stiffness, 0.0, 100.0)
        _check_range("cloth.damping", self.damping, 0.0, 1.0)
        _check_range("cloth.friction", self.friction, 0.0, 2.0)
        for name in ("colour_hue", "colour_saturation", "colour_value"):
            _check_range(f"cloth.{name}", getattr(self, name), 0.0, 1.0)

    @property
    def size_ranges_m(self) -> tuple[Range, Range]:
        """(width, length) ranges [m] in force: the explicit ones, else the preset's."""
        if self.width_m is not None and self.length_m is not None:
            return self.width_m, self.length_m
        return SIZE_PRESETS[self.size_preset]

    def sample(self, rng: np.random.Generator) -> ClothParams:
        """Draw one cloth."""
        width_range, length_range = self.size_ranges_m
        hsv = [_uniform(rng, r) for r in (self.colour_hue, self.colour_saturation, self.colour_value)]
        return ClothParams(
            width_m=_uniform(rng, width_range),
            length_m=_uniform(rng, length_range),
            mass_kg=_uniform(rng, self.mass_kg),
            stretch_stiffness=_uniform(rng, self.stretch_stiffness),
            bend_stiffness=_uniform(rng, self.bend_stiffness),
            damping=_uniform(rng, self.damping),
            friction=_uniform(rng, self.friction),
            rgba=_hsv_to_rgba(*hsv),
        )


def _hsv_to_rgba(h: float, s: float, v: float) -> tuple[float, float, float, float]:
    i = int(h * 6.0) % 6
    f = h * 6.0 - int(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    rgb = [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]
    return (rgb[0], rgb[1], rgb[2], 1.0)


@dataclass(frozen=True)
class ClothParams:
    """One concrete cloth (a sample of ClothRanges)."""

    width_m: float
    length_m: float
    mass_kg: float
    stretch_stiffness: float
    bend_stiffness: float
    damping: float
    friction: float
    rgba: tuple[float, float, float, float] = (0.2, 0.4, 0.8, 1.0)

    def __post_init__(self) -> None:
        for name in ("width_m", "length_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and _SIZE_LIMITS_M[0] <= value <= _SIZE_LIMITS_M[1]):
                raise ValueError(f"cloth {name} = {value!r} must be within {_SIZE_LIMITS_M} m")
        if not (math.isfinite(self.mass_kg) and self.mass_kg > 0):
            raise ValueError(f"cloth mass_kg = {self.mass_kg!r} must be positive")
        for name in ("stretch_stiffness", "bend_stiffness", "damping", "friction"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"cloth {name} = {value!r} must be finite and non-negative")

    @property
    def flat_area_m2(self) -> float:
        """C_max: the area of the cloth laid flat [m^2]."""
        return self.width_m * self.length_m


@dataclass(frozen=True)
class PhysicsConfig:
    """PyBullet settings for the cloth world."""

    grid_per_edge: int = 16
    """Cloth vertices per edge (the mesh is grid_per_edge^2 vertices)."""
    time_step_s: float = 0.002
    """Physics step [s] (2 ms keeps k dt^2/m_node <= 1 for the default ranges on a 16^2 grid; bench/sim_speed.py)."""
    collision_margin_m: float = 0.004
    """Soft-body collision margin [m]; also the cloth's resting height above the table."""
    self_collision: bool = False
    """Cloth self-collision (several times slower; folded layers need margin about 0.002 m)."""
    stability_limit: float = 0.7
    """Upper bound of stretch_stiffness * dt^2 / node_mass (explicit mass-spring stability). The linear bound is
    about 1; with table contacts and fast grasps, cloths near 1 sometimes blew through the table (measured)."""
    guard_max_abs_m: float = 2.0
    """A cloth vertex farther than this from the world origin on any axis is an explosion [m]."""
    guard_max_step_s: float = 0.25
    """A single physics step taking longer than this (wall clock) is an explosion [s]."""
    guard_every_n_steps: int = 10
    """Check the vertices for explosions every this many steps."""

    def __post_init__(self) -> None:
        if not (4 <= self.grid_per_edge <= 64):
            raise ValueError(f"physics.grid_per_edge = {self.grid_per_edge} must be in [4, 64]")
        if not (1e-4 <= self.time_step_s <= 0.01):
            raise ValueError(f"physics.time_step_s = {self.time_step_s} must be in [0.0001, 0.01] s")
        if not (0.0005 <= self.collision_margin_m <= 0.02):
            raise ValueError(f"physics.collision_margin_m = {self.collision_margin_m} must be in [0.0005, 0.02] m")
        if not (0.1 <= self.stability_limit <= 4.0):
            raise ValueError(f"physics.stability_limit = {self.stability_limit} must be in [0.1, 4.0]")
        if not (0.5 <= self.guard_max_abs_m <= 100.0):
            raise ValueError(f"physics.guard_max_abs_m = {self.guard_max_abs_m} must be in [0.5, 100] m")
        if not (0.001 <= self.guard_max_step_s <= 60.0):
            raise ValueError(f"physics.guard_max_step_s = {self.guard_max_step_s} must be in [0.001, 60] s")
        if not (1 <= self.guard_every_n_steps <= 1000):
            raise ValueError(f"physics.guard_every_n_steps = {self.guard_every_n_steps} must be in [1, 1000]")

    def stability_number(self, stretch_stiffness: float, mass_kg: float) -> float:
        """k dt^2 / m_node for a cloth of this stiffness [N/m] and total mass [kg]."""
        return stretch_stiffness * self.time_step_s**2 / (mass_kg / self.grid_per_edge**2)


@dataclass(frozen=True)
class CrumpleConfig:
    """Crumpling as cloth benchmarks do it: grasp one point, lift until the cloth hangs free, lay it down; repeat.

    As in the household cloth benchmark's protocol the hanging cloth is put down in a crumpled
    configuration (lowered while moving sideways) rather than dropped from height, which in this sim
    either piles it into a tight heap (coverage about 0.2) or lets it topple out of the robot's reach.
    """

    repetitions: tuple[int, int] = (1, 2)
    """Inclusive range of grasp-lift-drop repetitions."""
    lift_factor: float = 1.5
    """Lift height as a multiple of the cloth's longer edge (the cloth must hang free) [-]."""
    lift_speed_mps: float = 0.8
    """Gripper speed while lifting [m/s]."""
    drop_offset_m: float = 0.12
    """Largest horizontal offset of the drop point from the workspace centre [m]."""
    settle_s: float = 1.5
    """Time to let the cloth settle after each drop [s]."""
    drape_m: float = 0.2
    """Horizontal distance the gripper travels while laying the hanging cloth down [m]."""
    release_height_m: float = 0.05
    """Gripper height at which the cloth is let go [m]."""

    def __post_init__(self) -> None:
        lo, hi = self.repetitions
        if not (1 <= lo <= hi <= 10):
            raise ValueError(f"crumple.repetitions = {self.repetitions} must satisfy 1 <= low <= high <= 10")
        if not (1.0 <= self.lift_factor <= 3.0):
            raise ValueError(f"crumple.lift_factor = {self.lift_factor} must be in [1.0, 3.0]")
        if not (0.05 <= self.lift_speed_mps <= 3.0):
            raise ValueError(f"crumple.lift_speed_mps = {self.lift_speed_mps} must be in [0.05, 3.0] m/s")
        if not (0.0 <= self.drop_offset_m <= 0.3):
            raise ValueError(f"crumple.drop_offset_m = {self.drop_offset_m} must be in [0, 0.3] m")
        if not (0.1 <= self.settle_s <= 10.0):
            raise ValueError(f"crumple.settle_s = {self.settle_s} must be in [0.1, 10] s")
        if not (0.0 <= self.drape_m <= 0.5):
            raise ValueError(f"crumple.drape_m = {self.drape_m} must be in [0, 0.5] m")
        if not (0.0 <= self.release_height_m <= 1.5):
            raise ValueError(f"crumple.release_height_m = {self.release_height_m} must be in [0, 1.5] m")


@dataclass(frozen=True)
class GripperConfig:
    """The grasp model: attach the cloth vertex nearest the fingertip."""

    grasp_radius_m: float = 0.03
    """A grasp succeeds if a cloth vertex lies within this distance of the TCP [m]; else it is a miss."""

    def __post_init__(self) -> None:
        if not (0.001 <= self.grasp_radius_m <= 0.2):
            raise ValueError(f"gripper.grasp_radius_m = {self.grasp_radius_m} must be in [0.001, 0.2] m")


MIN_NODE_MASS_KG = 7e-4
"""Least cloth mass per node (after the carriers' share) with which the drag's anchors stayed stable (measured)."""


@dataclass(frozen=True)
class AeroConfig:
    """Air drag on the cloth's faces (qdp_franka_sim.core.aero): PyBullet's deformable world has none."""

    enabled: bool = False
    """Apply the drag; False is PyBullet's cloth in vacuum (cheaper; what every figure before the drag used)."""
    air_density_kg_m3: float = 1.2
    """Air at 20 C, sea level."""
    normal_drag_coefficient: float = 1.2
    """C_n of a face moving along its normal (a flat plate broadside to the flow: about 1.2)."""
    tangential_drag_coefficient: float = 0.02
    """C_t of a face moving in its own plane (skin friction of a rough plate: about 0.01-0.05)."""
    carrier_mass_fraction: float = 0.1
    """Share of each node's mass held by its collision-free carrier body, to which the drag is applied."""
    guard_max_speed_mps: float = 20.0
    """A cloth node faster than this is an explosion (the anchors can fling a too-light cloth) [m/s]."""

    def __post_init__(self) -> None:
        if not (0.0 <= self.air_density_kg_m3 <= 10.0):
            raise ValueError(f"aero.air_density_kg_m3 = {self.air_density_kg_m3} must be in [0, 10] kg/m^3")
        if not (0.0 <= self.normal_drag_coefficient <= 5.0):
            raise ValueError(f"aero.normal_drag_coefficient = {self.normal_drag_coefficient} must be in [0, 5]")
        if not (0.0 <= self.tangential_drag_coefficient <= 1.0):
            raise ValueError(f"aero.tangential_drag_coefficient = {self.tangential_drag_coefficient} must be "
                             "in [0, 1]")
        if not (0.02 <= self.carrier_mass_fraction <= 0.5):
            raise ValueError(f"aero.carrier_mass_fraction = {self.carrier_mass_fraction} must be in [0.02, 0.5]")
        if not (1.0 <= self.guard_max_speed_mps <= 1000.0):
            raise ValueError(f"aero.guard_max_speed_mps = {self.guard_max_speed_mps} must be in [1, 1000] m/s")


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulator core needs; loaded from config/sim.yaml (`sim_node: ros__parameters:`)."""

    seed: int = 0
    """Seed of the episode's random generator."""
    with_arm: bool = False
    """Load the Panda (arm mode); False for the fast gripper only (training)."""
    cloth: ClothRanges = field(default_factory=ClothRanges)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    crumple: CrumpleConfig = field(default_factory=CrumpleConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    workspace: Workspace = field(default_factory=Workspace)
    aero: AeroConfig = field(default_factory=AeroConfig)
    robot: JointNaming = field(default_factory=JointNaming)
    """The joint names sim_node publishes the arm under (`panda` or `fr3`); the simulated Panda is the same."""

    def __post_init__(self) -> None:
        if not (0 <= self.seed < 2**32):
            raise ValueError(f"seed = {self.seed} must be in [0, 2^32)")
        worst = self.physics.stability_number(self.cloth.stretch_stiffness[1], self.cloth.mass_kg[0])
        if worst > self.physics.stability_limit:
            raise ValueError(
                f"cloth.stretch_stiffness up to {self.cloth.stretch_stiffness[1]} N/m with cloth.mass_kg down to "
                f"{self.cloth.mass_kg[0]} kg on a {self.physics.grid_per_edge}^2 grid at physics.time_step_s "
                f"{self.physics.time_step_s} s gives k dt^2/m_node = {worst:.2f} > physics.stability_limit "
                f"{self.physics.stability_limit}: the cloth would explode. Lower the stiffness or the time step, "
                "raise the mass, or use a coarser grid"
            )
        if self.aero.enabled:
            node_kg = (1.0 - self.aero.carrier_mass_fraction) * self.cloth.mass_kg[0] / self.physics.grid_per_edge**2
            if node_kg < MIN_NODE_MASS_KG:
                raise ValueError(
                    f"aero.enabled with cloth.mass_kg down to {self.cloth.mass_kg[0]} kg on a "
                    f"{self.physics.grid_per_edge}^2 grid leaves {node_kg:.2e} kg per node after the carriers' "
                    f"share (aero.carrier_mass_fraction {self.aero.carrier_mass_fraction}); the drag's anchors "
                    f"need at least {MIN_NODE_MASS_KG:.0e} kg per node (measured, see qdp_franka_sim.core.aero). "
                    "Use a coarser grid, a heavier cloth or a smaller carrier_mass_fraction"
                )
