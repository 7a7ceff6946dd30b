"""The paper's three manipulation primitives as Cartesian TCP trajectories, and goal validation.

- pick-and-place: lift the grasped point to height h (above the table), carry it over the place point,
  lower it, release; lift + carry + lower take exactly the transfer time t.
- drag: pick-and-place with h = 0: the grasped point slides over the table from pick to place in t.
- dynamic: a semicircle in the vertical plane through pick and place, its angle following the
  rest-to-rest quintic alpha(t) = pi (10 s^3 - 15 s^4 + 6 s^5), s = t / T, which reaches the TCP speed v at
  the mid-point when T = 15 pi r / (8 v) (r = half the pick-place distance).

Each plan starts at the TCP's current position: approach above the pick point, descend, grasp, the
primitive itself, release, retreat upwards. Nothing here touches a simulator or a robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qdp_common.fields import bounded, check_bounds
from qdp_common.workspace import Workspace
from qdp_primitives.core.trajectory import CartesianTrajectory, Event, RestToRestProfile, Segment, line_segment

PRIMITIVES = ("pick_and_place", "drag", "dynamic")
INCREASING = "a non-empty, strictly increasing list"


class GoalError(ValueError):
    """A primitive goal that must not be executed; the message names the field, the value and what is allowed."""


@dataclass(frozen=True)
class PrimitiveConfig:
    """Discrete parameter sets of the primitives (the theta-net's action space) and the fixed motions around them."""

    lift_heights_m: tuple[float, ...] = bounded((0.1, 0.2, 0.3, 0.4, 0.5), 0.02, 0.8, rule=INCREASING)
    """Pick-and-place lift heights above the table [m]."""
    durations_s: tuple[float, ...] = bounded((10.0, 11.0, 12.0, 13.0, 14.0, 15.0), 0.5, 60.0, rule=INCREASING)
    """Pick-and-place and drag transfer times, pick to place [s]."""
    mid_speeds_mps: tuple[float, ...] = bounded((0.08, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5), 0.01, 2.0, rule=INCREASING)
    """Dynamic primitive TCP speeds at the semicircle's mid-point [m/s]."""
    grasp_height_m: float = bounded(0.005, 0.0, 0.05)
    """TCP height above the table at which the cloth is grasped and released (for drag, the sliding height) [m]."""
    approach_height_m: float = bounded(0.10, 0.02, 0.3)
    """Height above the pick point from which the TCP descends to grasp, and of the retreat above the place [m]."""
    approach_speed_mps: float = bounded(0.25, 0.02, 1.0)
    """Average speed of approach, descent and retreat (these moves take at least 1 s) [m/s]."""
    min_dynamic_distance_m: float = bounded(0.04, 0.005, 0.5)
    """Shortest pick-place distance of a dynamic semicircle [m]."""
    settle_s: float = bounded(1.0, 0.0, 10.0)
    """Time the cloth is given after the retreat before the outcome is measured [s]."""

    def __post_init__(self) -> None:
        check_bounds(self, "primitives.")
        for name in ("lift_heights_m", "durations_s", "mid_speeds_mps"):
            values = list(getattr(self, name))
            if not values or values != sorted(set(values)):
                raise ValueError(f"primitives.{name} = {values} must be {INCREASING}")


def _check_kind(primitive: str) -> str:
    if primitive not in PRIMITIVES:
        raise GoalError(f"unknown primitive {primitive!r}; allowed: {list(PRIMITIVES)}")
    return primitive


@dataclass(frozen=True)
class PrimitiveGoal:
    """A primitive to execute. Parameters a primitive does not use must be 0."""

    primitive: str
    pick_m: np.ndarray
    """(3,) pick point in the world frame [m] (z: the cloth surface height there; clamped up to the grasp height)."""
    place_m: np.ndarray
    """(3,) place point in the world frame [m]."""
    lift_height_m: float = 0.0
    duration_s: float = 0.0
    mid_speed_mps: float = 0.0


def validate(goal: PrimitiveGoal, config: PrimitiveConfig, workspace: Workspace) -> None:
    """Raise GoalError if the goal is unknown, non-finite, outside the workspace or off its parameter set."""
    _check_kind(goal.primitive)
    for name in ("pick_m", "place_m"):
        point = np.asarray(getattr(goal, name), dtype=float)
        if point.shape != (3,):
            raise GoalError(f"{name} must be a 3-vector [m], got shape {point.shape}")
        problem = workspace.violation(point)
        if problem is not None:
            raise GoalError(f"{name} {np.round(point, 4).tolist()} rejected: {problem}")
    for name in ("lift_height_m", "duration_s", "mid_speed_mps"):
        if not math.isfinite(getattr(goal, name)):
            raise GoalError(f"{name} = {getattr(goal, name)!r} is not finite")
    used = {"pick_and_place": ("lift_height_m", "duration_s"), "drag": ("duration_s",),
            "dynamic": ("mid_speed_mps",)}[goal.primitive]
    sets = {"lift_height_m": config.lift_heights_m, "duration_s": config.durations_s,
            "mid_speed_mps": config.mid_speeds_mps}
    for name, allowed in sets.items():
        value = getattr(goal, name)
        if name in used and not any(abs(value - a) <= 1e-6 for a in allowed):
            raise GoalError(f"{goal.primitive}: {name} = {value} is not one of the allowed values {list(allowed)}")
        if name not in used and value != 0.0:
            raise GoalError(f"{goal.primitive} takes no {name} (got {value}); leave it 0")
    if goal.primitive == "dynamic":
        distance = float(np.linalg.norm(np.asarray(goal.place_m)[:2] - np.asarray(goal.pick_m)[:2]))
        if distance < config.min_dynamic_distance_m:
            raise GoalError(f"dynamic: pick and place are {distance:.3f} m apart; the semicircle needs at least "
                            f"{config.min_dynamic_distance_m} m")
        if distance / 2 + max(config.grasp_height_m, float(goal.pick_m[2])) > workspace.z_max_m:
            raise GoalError(f"dynamic: a {distance:.3f} m semicircle rises to {distance / 2:.3f} m, above the "
                            f"workspace's z_max {workspace.z_max_m} m")


def semicircle_period_s(radius_m: float, mid_speed_mps: float) -> float:
    """T such that the quintic semicircle of radius r reaches `mid_speed_mps` at its mid-point: 15 pi r / (8 v)."""
    return 15.0 * math.pi * radius_m / (8.0 * mid_speed_mps)


def semicircle_segment(pick_m: np.ndarray, place_m: np.ndarray, mid_speed_mps: float) -> Segment:
    """The dynamic primitive's arc from pick to place, rest to rest, bulging upwards in their vertical plane."""
    start, end = np.asarray(pick_m, float), np.asarray(place_m, float)
    centre = 0.5 * (start + end)
    radius = 0.5 * float(np.linalg.norm(end - start))
    axis = (end - start) / (2 * radius)
    up = np.array([0.0, 0.0, 1.0]) - axis[2] * axis  # vertical, made orthogonal to the chord
    up /= np.linalg.norm(up)
    period = semicircle_period_s(radius, mid_speed_mps)

    def sample(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = min(max(t / period, 0.0), 1.0)
        alpha = math.pi * (10 * s**3 - 15 * s**4 + 6 * s**5)
        dalpha = math.pi * (30 * s**2 - 60 * s**3 + 30 * s**4) / period
        ddalpha = math.pi * (60 * s - 180 * s**2 + 120 * s**3) / period**2
        radial = -math.cos(alpha) * axis + math.sin(alpha) * up  # from the centre to the TCP
        tangent = math.sin(alpha) * axis + math.cos(alpha) * up  # d(radial)/d(alpha)
        pos = centre + radius * radial
        vel = radius * dalpha * tangent
        acc = radius * (ddalpha * tangent - dalpha**2 * radial)
        return pos, vel, acc

    return Segment("semicircle", period, sample, Event.RELEASE, holds_cloth=True)


def _move_time(start: np.ndarray, end: np.ndarray, speed_mps: float) -> float:
    return max(1.0, float(np.linalg.norm(end - start)) / speed_mps)


def retreat_after_miss(from_m: np.ndarray, config: PrimitiveConfig) -> Segment:
    """After a missed grasp there is nothing to carry: straight up from `from_m` by the approach height."""
    start = np.asarray(from_m, float)
    above = start + np.array([0.0, 0.0, config.approach_height_m])
    return line_segment("retreat", start, above, _move_time(start, above, config.approach_speed_mps))


def plan(goal: PrimitiveGoal, config: PrimitiveConfig, workspace: Workspace, start_tcp_m: np.ndarray,
         R_world_tcp: np.ndarray) -> CartesianTrajectory:
    """Validate `goal` and plan its whole motion from the TCP's current position `start_tcp_m` (3,)."""
    validate(goal, config, workspace)
    z_grasp = config.grasp_height_m
    pick = np.asarray(goal.pick_m, float).copy()
    place = np.asarray(goal.place_m, float).copy()
    pick[2] = max(pick[2], z_grasp)
    place[2] = z_grasp
    above_pick = pick + np.array([0.0, 0.0, config.approach_height_m])
    above_place = place + np.array([0.0, 0.0, config.approach_height_m])
    speed = config.approach_speed_mps
    start = np.asarray(start_tcp_m, float)
    segments = [
        line_segment("approach", start, above_pick, _move_time(start, above_pick, speed)),
        line_segment("descend", above_pick, pick, _move_time(above_pick, pick, speed), Event.GRASP),
    ]
    segments += _primitive_segments(goal, pick, place)
    segments.append(line_segment("retreat", place, above_place, _move_time(place, above_place, speed)))
    trajectory = CartesianTrajectory(tuple(segments), np.asarray(R_world_tcp, float))
    _check_inside(trajectory, workspace)
    return trajectory


def goal_problem(goal: PrimitiveGoal, config: PrimitiveConfig, workspace: Workspace,
                 start_tcp_m: np.ndarray | None = None) -> str | None:
    """Why `plan` would reject `goal` (the GoalError's message), or None if it would plan it. Without the
    TCP's position the approach starts above the pick (what a policy can check without the robot's state)."""
    try:
        if start_tcp_m is None:
            validate(goal, config, workspace)
            start_tcp_m = np.asarray(goal.pick_m, float) + np.array([0.0, 0.0, config.approach_height_m])
        plan(goal, config, workspace, start_tcp_m, np.eye(3))
    except GoalError as exc:
        return str(exc)
    return None


def _primitive_segments(goal: PrimitiveGoal, pick: np.ndarray, place: np.ndarray) -> list[Segment]:
    if goal.primitive == "dynamic":
        return [semicircle_segment(pick, place, goal.mid_speed_mps)]
    if goal.primitive == "drag":
        return [line_segment("drag", pick, place, goal.duration_s, Event.RELEASE, holds_cloth=True)]
    lift_top = np.array([pick[0], pick[1], goal.lift_height_m])
    place_top = np.array([place[0], place[1], goal.lift_height_m])
    waypoints = [pick, lift_top, place_top, place]
    lengths = np.array([np.linalg.norm(b - a) for a, b in zip(waypoints[:-1], waypoints[1:])])
    # Each leg gets its shortest feasible time plus a share of the rest in proportion to its length, so a
    # very short leg (pick next to place) is never squeezed below what the limits allow; the total stays t.
    minimum = np.array([RestToRestProfile.min_duration(float(length)) for length in lengths])
    spare = goal.duration_s - minimum.sum()
    if spare < 0:
        raise GoalError(f"pick_and_place: lift, carry and lower need {minimum.sum():.2f} s, more than "
                        f"duration_s = {goal.duration_s} s")
    share = lengths / lengths.sum() if lengths.sum() > 0 else np.full(3, 1.0 / 3.0)
    times = minimum + spare * share
    names = ("lift", "carry", "lower")
    return [
        line_segment(name, a, b, float(t), Event.RELEASE if name == "lower" else Event.NONE, holds_cloth=True)
        for name, a, b, t in zip(names, waypoints[:-1], waypoints[1:], times)
    ]


def _check_inside(trajectory: CartesianTrajectory, workspace: Workspace, dt_s: float = 0.02) -> None:
    for point in trajectory.positions(dt_s):
        problem = workspace.violation(point)
        if problem is not None:
            raise GoalError(f"the planned motion leaves the workspace at {np.round(point, 3).tolist()}: {problem}")
