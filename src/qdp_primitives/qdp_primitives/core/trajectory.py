"""Time-parametrised Cartesian trajectories of the TCP, with grasp and release events.

A trajectory is a sequence of segments, each a path sampled by `sample(t) -> (pos, vel, acc)` on its
own time axis [0, duration]. The TCP orientation is constant along a primitive (the hand points down), so
only the position is planned; the orientation is carried as `R_world_tcp`.

Segments that start and end at rest are time-parametrised with ruckig along a 1-D path parameter
(plan once, sample many), which keeps the path exactly on the line and the motion jerk-limited.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory


class Event(StrEnum):
    """What the gripper does at the end of a segment."""

    NONE = "none"
    GRASP = "grasp"
    RELEASE = "release"


Sampler = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Segment:
    """One piece of a trajectory: `sample(t)` for t in [0, duration_s] gives (3,) pos [m], vel [m/s], acc [m/s^2]."""

    name: str
    duration_s: float
    sample: Sampler = field(repr=False)
    event_at_end: Event = Event.NONE
    holds_cloth: bool = False
    """True while the cloth is expected to be held (between grasp and release)."""


def _ruckig_rest_to_rest(length: float, minimum_duration_s: float, max_vel: float, max_acc: float,
                         max_jerk: float) -> Trajectory:
    """ruckig's time-optimal rest-to-rest motion over `length`, stretched to at least `minimum_duration_s`."""
    if not (math.isfinite(length) and length > 0):
        raise ValueError(f"profile length must be positive, got {length}")
    otg = Ruckig(1)
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [length], [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [max_vel], [max_acc], [max_jerk]
    inp.minimum_duration = minimum_duration_s
    traj = Trajectory(1)
    result = otg.calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise ValueError(f"ruckig could not plan a {length:.3f} long motion in {minimum_duration_s:.2f} s: {result}")
    return traj


@dataclass(frozen=True)
class RestToRestProfile:
    """A 1-D jerk-limited rest-to-rest motion of length `length` stretched to exactly `duration_s` (ruckig)."""

    length: float
    duration_s: float
    trajectory: Trajectory = field(repr=False)

    @staticmethod
    def plan(length: float, duration_s: float, max_vel: float = 2.0, max_acc: float = 4.0,
             max_jerk: float = 40.0) -> RestToRestProfile:
        """Plan s(t) from 0 to `length` (path units) in `duration_s` seconds; limits in path units per s^k."""
        traj = _ruckig_rest_to_rest(length, duration_s, max_vel, max_acc, max_jerk)
        if traj.duration > duration_s + 1e-6:
            raise ValueError(
                f"a {length:.3f} long motion needs {traj.duration:.2f} s within the limits "
                f"(v {max_vel}, a {max_acc}, j {max_jerk}); {duration_s:.2f} s is too short"
            )
        return RestToRestProfile(length, float(traj.duration), traj)

    @staticmethod
    def min_duration(length: float, max_vel: float = 2.0, max_acc: float = 4.0, max_jerk: float = 40.0) -> float:
        """Shortest rest-to-rest time for `length` within the limits (0 for a zero length) [s]."""
        if length <= 1e-9:
            return 0.0
        return float(_ruckig_rest_to_rest(length, 0.0, max_vel, max_acc, max_jerk).duration)

    def at(self, t: float) -> tuple[float, float, float]:
        """(s, ds/dt, d2s/dt2) at time t (clamped to [0, duration])."""
        tc = min(max(t, 0.0), self.duration_s)
        pos, vel, acc = self.trajectory.at_time(tc)
        if t >= self.duration_s:
            return self.length, 0.0, 0.0
        return float(pos[0]), float(vel[0]), float(acc[0])


def line_segment(name: str, start_m: np.ndarray, end_m: np.ndarray, duration_s: float,
                 event_at_end: Event = Event.NONE, holds_cloth: bool = False) -> Segment:
    """A straight rest-to-rest move from `start_m` to `end_m` in exactly `duration_s`."""
    start = np.asarray(start_m, dtype=float)
    end = np.asarray(end_m, dtype=float)
    delta = end - start
    length = float(np.linalg.norm(delta))
    if length < 1e-9:
        def still(_t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return start.copy(), np.zeros(3), np.zeros(3)

        return Segment(name, duration_s, still, event_at_end, holds_cloth)
    direction = delta / length
    profile = RestToRestProfile.plan(length, duration_s)

    def sample(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, ds, dds = profile.at(t)
        return start + direction * s, direction * ds, direction * dds

    return Segment(name, duration_s, sample, event_at_end, holds_cloth)


@dataclass(frozen=True)
class CartesianTrajectory:
    """Segments played one after the other; the TCP orientation `R_world_tcp` (3, 3) is constant."""

    segments: tuple[Segment, ...]
    R_world_tcp: np.ndarray = field(repr=False)

    @property
    def duration_s(self) -> float:
        """Total duration [s]."""
        return float(sum(s.duration_s for s in self.segments))

    def locate(self, t: float) -> tuple[int, float]:
        """(segment index, time within it) for global time t (clamped to the trajectory)."""
        acc = 0.0
        for i, seg in enumerate(self.segments):
            if t < acc + seg.duration_s or i == len(self.segments) - 1:
                return i, min(max(t - acc, 0.0), seg.duration_s)
            acc += seg.duration_s
        raise ValueError("empty trajectory")

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(3,) position [m], velocity [m/s], acceleration [m/s^2] of the TCP at global time t."""
        i, local = self.locate(t)
        return self.segments[i].sample(local)

    def positions(self, dt_s: float) -> np.ndarray:
        """(K, 3) positions sampled every `dt_s` (end included), for checks and plots."""
        times = np.append(np.arange(0.0, self.duration_s, dt_s), self.duration_s)
        return np.array([self.sample(float(t))[0] for t in times])
