"""Configuration of the simulated table, cloth and physics, with the paper's domain randomisation.

Every range is a `(low, high)` pair, sampled uniformly with a `numpy.random.Generator`. Stiffnesses are
PyBullet mass-spring coefficients: `stretch_stiffness` is the elastic stiffness of each structural and
shear spring [N/m] (on a square lattice this is also the sheet's 2-D stretch modulus, independent of the
grid resolution), `bend_stiffness` that of the bending springs [N/m], `damping` the spring damping [N s/m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from qdp_common.core.camera import CameraConfig
from qdp_common.core.robot import JointNaming
from qdp_common.fields import bounded, check_bounds, field_range, field_rule, ruled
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
PAIR = "a (low, high) pair with low <= high"


def _check_pairs(obj: object, prefix: str) -> None:
    """Every (low, high) field of `obj` made with `bounded(..., rule=PAIR)`: ordered and within its range."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        if field_rule(f) != PAIR or value is None:
            continue
        low, high = field_range(f)
        if len(value) != 2 or not all(math.isfinite(v) for v in value):
            raise ValueError(f"{prefix}{f.name} = {value!r} must be a finite (low, high) pair")
        lo, hi = value
        if not (low <= lo <= hi <= high):
            raise ValueError(f"{prefix}{f.name} = ({lo}, {hi}) must satisfy {low} <= low <= high <= {high}")


def _uniform(rng: np.random.Generator, value: Range) -> float:
    return float(rng.uniform(value[0], value[1])) if value[1] > value[0] else float(value[0])


@dataclass(frozen=True)
class ClothRanges:
    """Domain-randomisation ranges of the cloth. Sizes come from a named preset unless given explicitly."""

    size_preset: str = ruled("normal", f"one of {sorted(SIZE_PRESETS)}")
    """One of SIZE_PRESETS; ignored where `width_m` and `length_m` are both given."""
    width_m: Range | None = bounded(None, *_SIZE_LIMITS_M, rule=PAIR)
    """Override of the preset's width range (along world x) [m]."""
    length_m: Range | None = bounded(None, *_SIZE_LIMITS_M, rule=PAIR)
    """Override of the preset's length range (along world y) [m]."""
    mass_kg: Range = bounded((0.15, 0.30), 0.01, 2.0, rule=PAIR)
    """Total cloth mass [kg]."""
    stretch_stiffness: Range = bounded((60.0, 100.0), 1.0, 1000.0, rule=PAIR)
    """Structural/shear spring stiffness [N/m]. Below about 40 N/m the cloth is so stretchy that it soaks up the
    dynamics: the dynamic primitive's speed then hardly changes the outcome (bench/parameter_sensitivity.py)."""
    bend_stiffness: Range = bounded((0.05, 0.3), 0.0, 100.0, rule=PAIR)
    """Bending spring stiffness [N/m]. Above about 0.3 N/m a folded flap of a 16^2 cloth springs back open
    (linear springs between second neighbours resist a fold far more than real cloth does)."""
    damping: Range = bounded((0.01, 0.05), 0.0, 1.0, rule=PAIR)
    """Spring damping [N s/m]."""
    friction: Range = bounded((0.5, 1.0), 0.0, 2.0, rule=PAIR)
    """Cloth-table Coulomb friction coefficient."""
    colour_hue: Range = bounded((0.0, 1.0), 0.0, 1.0, rule=PAIR)
    """Hue range of the cloth colour, in [0, 1]."""
    colour_saturation: Range = bounded((0.4, 0.9), 0.0, 1.0, rule=PAIR)
    """Saturation range of the cloth colour, in [0, 1]."""
    colour_value: Range = bounded((0.5, 0.95), 0.0, 1.0, rule=PAIR)
    """Value (brightness) range of the cloth colour, in [0, 1]."""

    def __post_init__(self) -> None:
        if self.size_preset not in SIZE_PRESETS:
            raise ValueError(f"cloth.size_preset = {self.size_preset!r} is unknown; allowed: {sorted(SIZE_PRESETS)}")
        if (self.width_m is None) != (self.length_m is None):
            raise ValueError("cloth.width_m and cloth.length_m must be given together (or neither, to use the preset)")
        _check_pairs(self, "cloth.")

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

    grid_per_edge: int = bounded(16, 4, 64)
    """Cloth vertices per edge (the mesh is grid_per_edge^2 vertices)."""
    time_step_s: float = bounded(0.002, 1e-4, 0.01)
    """Physics step [s] (2 ms keeps k dt^2/m_node <= 1 for the default ranges on a 16^2 grid; bench/sim_speed.py)."""
    collision_margin_m: float = bounded(0.004, 0.0005, 0.02)
    """Soft-body collision margin [m]; also the cloth's resting height above the table."""
    self_collision: bool = False
    """Cloth self-collision (several times slower; folded layers need margin about 0.002 m)."""
    stability_limit: float = bounded(0.7, 0.1, 4.0)
    """Upper bound of stretch_stiffness * dt^2 / node_mass (explicit mass-spring stability). The linear bound is
    about 1; with table contacts and fast grasps, cloths near 1 sometimes blew through the table (measured)."""
    guard_max_abs_m: float = bounded(2.0, 0.5, 100.0)
    """A cloth vertex farther than this from the world origin on any axis is an explosion [m]."""
    guard_max_step_s: float = bounded(0.25, 0.001, 60.0)
    """A single physics step taking longer than this (wall clock) is an explosion [s]."""
    guard_every_n_steps: int = bounded(10, 1, 1000)
    """Check the vertices for explosions every this many steps."""

    def __post_init__(self) -> None:
        check_bounds(self, "physics.")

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

    repetitions: tuple[int, int] = bounded((1, 2), 1, 10, rule=PAIR)
    """Inclusive range of grasp-lift-drop repetitions."""
    lift_factor: float = bounded(1.5, 1.0, 3.0)
    """Lift height as a multiple of the cloth's longer edge (the cloth must hang free) [-]."""
    lift_speed_mps: float = bounded(0.8, 0.05, 3.0)
    """Gripper speed while lifting [m/s]."""
    drop_offset_m: float = bounded(0.12, 0.0, 0.3)
    """Largest horizontal offset of the drop point from the workspace centre [m]."""
    settle_s: float = bounded(1.5, 0.1, 10.0)
    """Time to let the cloth settle after each drop [s]."""
    drape_m: float = bounded(0.2, 0.0, 0.5)
    """Horizontal distance the gripper travels while laying the hanging cloth down [m]."""
    release_height_m: float = bounded(0.05, 0.0, 1.5)
    """Gripper height at which the cloth is let go [m]."""

    def __post_init__(self) -> None:
        _check_pairs(self, "crumple.")
        check_bounds(self, "crumple.")


@dataclass(frozen=True)
class GripperConfig:
    """The grasp model: attach the cloth vertex nearest the fingertip."""

    grasp_radius_m: float = bounded(0.03, 0.001, 0.2)
    """A grasp succeeds if a cloth vertex lies within this distance of the TCP [m]; else it is a miss."""

    def __post_init__(self) -> None:
        check_bounds(self, "gripper.")


MIN_NODE_MASS_KG = 7e-4
"""Least cloth mass per node (after the carriers' share) with which the drag's anchors stayed stable (measured)."""


@dataclass(frozen=True)
class AeroConfig:
    """Air drag on the cloth's faces (qdp_franka_sim.core.aero): PyBullet's deformable world has none."""

    enabled: bool = False
    """Apply the drag; False is PyBullet's cloth in vacuum (cheaper; what every figure before the drag used)."""
    air_density_kg_m3: float = bounded(1.2, 0.0, 10.0)
    """Air at 20 C, sea level."""
    normal_drag_coefficient: float = bounded(1.2, 0.0, 5.0)
    """C_n of a face moving along its normal (a flat plate broadside to the flow: about 1.2)."""
    tangential_drag_coefficient: float = bounded(0.02, 0.0, 1.0)
    """C_t of a face moving in its own plane (skin friction of a rough plate: about 0.01-0.05)."""
    carrier_mass_fraction: float = bounded(0.1, 0.02, 0.5)
    """Share of each node's mass held by its collision-free carrier body, to which the drag is applied."""
    guard_max_speed_mps: float = bounded(20.0, 1.0, 1000.0)
    """A cloth node faster than this is an explosion (the anchors can fling a too-light cloth) [m/s]."""

    def __post_init__(self) -> None:
        check_bounds(self, "aero.")


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulator core needs; loaded from config/sim.yaml (`sim_node: ros__parameters:`)."""

    seed: int = bounded(0, 0, 2**32 - 1)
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
        check_bounds(self)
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
