"""Property-based: whatever a PrimitiveGoal message holds, the goal is either refused with a GoalError that says
why, or planned as a motion that stays inside the workspace with its parameter from its set and a first torque
inside the limits. Nothing else: no other exception, no unsafe command."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qdp_common.workspace import Workspace
from qdp_franka_sim.core.panda import HOME_Q
from qdp_primitives.core.impedance import CartesianImpedanceController
from qdp_primitives.core.load import load_primitives_config
from qdp_primitives.core.primitives import PRIMITIVES, GoalError, validate
from qdp_primitives.core.stepper import PrimitiveRun, Torque

from arm_util import impedance_controller

CONFIG = load_primitives_config()
WORKSPACE = Workspace()
OUTCOMES = {"refused": 0, "planned": 0}
"""What the fuzzed goals came to; the last test checks that the sample held both."""
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)
TEXT = st.one_of(st.sampled_from([*PRIMITIVES, "", "Dynamic", "drag ", "fold"]), st.text(max_size=300),
                 st.integers(1, 10_000).map(lambda n: "x" * n))


FIELDS = ("primitive", "frame_id", "pick.x", "pick.y", "pick.z", "place.x", "place.y", "place.z", "lift_height_m",
          "duration_s", "mid_speed_mps")


@st.composite
def goal_messages(draw: st.DrawFn) -> object:
    """A valid goal with some of its fields (none, one, or every one) replaced by random values."""
    from qdp_interfaces.msg import PrimitiveGoal

    p = CONFIG.primitives
    primitive = draw(st.sampled_from(PRIMITIVES))
    pick = (draw(st.floats(0.35, 0.65)), draw(st.floats(-0.25, 0.25)), 0.0)
    place = (pick[0] + draw(st.sampled_from([-0.1, 0.1])), pick[1] + draw(st.floats(-0.05, 0.05)), 0.0)
    params = {"lift_height_m": 0.0, "duration_s": 0.0, "mid_speed_mps": 0.0}
    if primitive == "pick_and_place":
        params.update(lift_height_m=draw(st.sampled_from(p.lift_heights_m)),
                      duration_s=draw(st.sampled_from(p.durations_s)))
    elif primitive == "drag":
        params["duration_s"] = draw(st.sampled_from(p.durations_s))
    else:
        params["mid_speed_mps"] = draw(st.sampled_from(p.mid_speeds_mps))
    replaced = draw(st.one_of(st.just(()), st.sampled_from(FIELDS).map(lambda f: (f,)), st.just(FIELDS)))
    value = {f: (draw(TEXT) if f == "primitive" else draw(st.sampled_from(["map", "World", "w" * 300]))
                 if f == "frame_id" else draw(ANY_FLOAT)) for f in replaced}
    msg = PrimitiveGoal(goal_id=draw(st.text(max_size=50)), primitive=value.get("primitive", primitive))
    msg.header.frame_id = value.get("frame_id", draw(st.sampled_from(["", "world"])))
    for name, point, xyz in (("pick", msg.pick_world, pick), ("place", msg.place_world, place)):
        point.x, point.y, point.z = (value.get(f"{name}.{axis}", c) for axis, c in zip("xyz", xyz))
    for key, default in params.items():
        setattr(msg, key, value.get(key, default))
    int32 = st.integers(-2**31, 2**31 - 1)
    msg.pick_u, msg.pick_v, msg.place_u, msg.place_v = (draw(int32) for _ in range(4))
    return msg


@pytest.fixture(scope="module")
def controller() -> CartesianImpedanceController:
    return impedance_controller(config=CONFIG.impedance)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(msg=goal_messages())
def test_a_fuzzed_goal_is_refused_with_a_reason_or_planned_safely(msg: object,
                                                                    controller: CartesianImpedanceController) -> None:
    from qdp_primitives.ros.convert import goal_from_msg

    try:
        goal = goal_from_msg(msg)
        run = PrimitiveRun(goal, CONFIG.primitives, WORKSPACE, controller, np.array(HOME_Q))
    except GoalError as exc:
        assert str(exc).strip(), "a GoalError must say why"
        OUTCOMES["refused"] += 1
        return
    OUTCOMES["planned"] += 1
    validate(goal, CONFIG.primitives, WORKSPACE)  # what was planned passes the validation on its own
    assert goal.primitive in PRIMITIVES and msg.header.frame_id in ("", "world")
    for point in run.trajectory.positions(0.01):
        assert WORKSPACE.violation(point) is None, point
    q = np.array(HOME_Q)
    request = run.start(q, np.zeros(7))
    assert isinstance(request, Torque)
    assert np.all(np.isfinite(request.torque_nm))
    assert np.all(np.abs(request.torque_nm) <= np.array(CONFIG.impedance.torque_limits_nm) + 1e-9)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(values=st.lists(ANY_FLOAT, min_size=9, max_size=9), primitive=TEXT)
def test_validation_alone_never_raises_anything_but_a_goal_error(values: list[float], primitive: str) -> None:
    from qdp_primitives.core.primitives import PrimitiveGoal

    goal = PrimitiveGoal(primitive, np.array(values[0:3]), np.array(values[3:6]), *values[6:9])
    try:
        validate(goal, CONFIG.primitives, WORKSPACE)
    except GoalError as exc:
        assert str(exc).strip()
    else:
        assert all(math.isfinite(v) for v in values)


def test_the_fuzzed_sample_held_both_refused_and_planned_goals() -> None:
    # Runs after the property above (file order): a sample of only one kind would test half the claim.
    assert OUTCOMES["refused"] > 0 and OUTCOMES["planned"] > 0, OUTCOMES
