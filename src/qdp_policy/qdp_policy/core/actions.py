"""What the theta-net chooses: one primitive and the discrete values of its learnt parameter.

The paper's variants: P-n-P with QDP choosing the height (time fixed) or the time (height fixed), drag
choosing the time, dynamic choosing the mid-point speed. Fixed values default to the set's median, as MVP
uses "the median of the values proposed by QDP" (here: of the allowed values until QDP has proposed any).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from qdp_primitives.core.primitives import PrimitiveConfig, PrimitiveGoal

LEARNT_PARAMETERS: dict[str, tuple[str, ...]] = {
    "pick_and_place": ("lift_height_m", "duration_s"),
    "drag": ("duration_s",),
    "dynamic": ("mid_speed_mps",),
}
"""Which parameter each primitive may learn."""

_SET_OF = {"lift_height_m": "lift_heights_m", "duration_s": "durations_s", "mid_speed_mps": "mid_speeds_mps"}


MAX_MIN_MOVE_M = 0.3
"""Largest deployment floor on the pick-to-place distance [m] (QdpPolicy's `min_move_m`): beyond it most of
the workspace is out of reach of a pick near its middle."""

MAX_PLACE_MARGIN_M = 0.15
"""Largest deployment margin between a place and the workspace's edge [m] (QdpPolicy's `place_margin_m`): the
default workspace (0.42 x 0.70 m, cut by the reach circle) keeps a region about 0.12 x 0.40 m inside it."""


@dataclass(frozen=True)
class ActionSpec:
    """The primitive, the learnt parameter with its values, and the fixed values of the others."""

    primitive: str = "pick_and_place"
    """pick_and_place | drag | dynamic."""
    parameter: str = "lift_height_m"
    """The parameter the theta-net chooses: lift_height_m or duration_s (P-n-P), duration_s (drag),
    mid_speed_mps (dynamic)."""
    values: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5)
    """Its discrete values (must be the primitives config's set)."""
    fixed: dict[str, float] = field(default_factory=lambda: {"duration_s": 10.0})
    """The primitive's other parameters, held fixed."""

    def __post_init__(self) -> None:
        if self.primitive not in LEARNT_PARAMETERS:
            raise ValueError(f"action.primitive = {self.primitive!r} is unknown; allowed: {sorted(LEARNT_PARAMETERS)}")
        allowed = LEARNT_PARAMETERS[self.primitive]
        if self.parameter not in allowed:
            raise ValueError(f"action.parameter = {self.parameter!r} is not learnable for {self.primitive}; "
                             f"allowed: {list(allowed)}")
        if not self.values or not all(np.isfinite(self.values)):
            raise ValueError(f"action.values = {self.values} must be a non-empty list of finite numbers")
        expected_fixed = set(allowed) - {self.parameter}
        if set(self.fixed) != expected_fixed:
            raise ValueError(f"action.fixed = {self.fixed} must give exactly {sorted(expected_fixed)} for "
                             f"{self.primitive} learning {self.parameter}")

    @staticmethod
    def for_primitive(primitive: str, config: PrimitiveConfig, parameter: str | None = None,
                      fixed: dict[str, float] | None = None) -> ActionSpec:
        """The spec for `primitive` with the values from `config`; others fixed to their set's median."""
        allowed = LEARNT_PARAMETERS.get(primitive)
        if allowed is None:
            raise ValueError(f"unknown primitive {primitive!r}; allowed: {sorted(LEARNT_PARAMETERS)}")
        parameter = parameter or allowed[0]
        if parameter not in allowed:
            raise ValueError(f"{primitive} cannot learn {parameter!r}; allowed: {list(allowed)}")
        others = {name: median_value(getattr(config, _SET_OF[name])) for name in allowed if name != parameter}
        others.update(fixed or {})
        for name, value in others.items():
            if name in _SET_OF and not any(abs(value - a) <= 1e-6 for a in getattr(config, _SET_OF[name])):
                raise ValueError(f"fixed {name} = {value} is not one of the primitives config's values "
                                 f"{list(getattr(config, _SET_OF[name]))}; every goal would be rejected")
        return ActionSpec(primitive, parameter, tuple(getattr(config, _SET_OF[parameter])), others)

    @property
    def num_values(self) -> int:
        return len(self.values)

    def parameters(self, index: int) -> dict[str, float]:
        """The primitive's parameters for theta index `index`."""
        if not 0 <= index < len(self.values):
            raise IndexError(f"theta index {index} outside 0..{len(self.values) - 1}")
        return {**self.fixed, self.parameter: float(self.values[index])}

    def goal(self, pick_m: np.ndarray, place_m: np.ndarray, index: int) -> PrimitiveGoal:
        """The PrimitiveGoal for pick, place and theta index `index`."""
        return PrimitiveGoal(primitive=self.primitive, pick_m=np.asarray(pick_m, float),
                             place_m=np.asarray(place_m, float), **self.parameters(index))

    def to_dict(self) -> dict:
        return {"primitive": self.primitive, "parameter": self.parameter, "values": list(self.values),
                "fixed": dict(self.fixed)}

    @staticmethod
    def from_dict(data: dict) -> ActionSpec:
        return ActionSpec(data["primitive"], data["parameter"], tuple(float(v) for v in data["values"]),
                          {k: float(v) for k, v in data["fixed"].items()})


def median_value(values: tuple[float, ...]) -> float:
    """The lower median of a discrete set (one of its members)."""
    ordered = sorted(values)
    return float(ordered[(len(ordered) - 1) // 2])
