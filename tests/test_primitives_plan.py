"""Primitive planners: the quintic's boundary conditions and mid-point speed, each primitive's geometry,
goal validation, and a primitive executed in the sim moving the cloth."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from qdp_common.workspace import Workspace
from qdp_franka_sim.core.config import ClothParams, PhysicsConfig, SimConfig
from qdp_franka_sim.core.world import ClothWorld
from qdp_primitives.core.executor import HOME_TCP_M, R_TCP_DOWN, FastExecutor
from qdp_primitives.core.primitives import (
    GoalError,
    PrimitiveConfig,
    PrimitiveGoal,
    plan,
    semicircle_period_s,
    semicircle_segment,
    validate,
)
from qdp_primitives.core.trajectory import Event

CFG = PrimitiveConfig()
WS = Workspace()
PICK = np.array([0.40, 0.10, 0.02])
PLACE = np.array([0.62, -0.12, 0.0])
HOME = np.array(HOME_TCP_M)


def goal(kind: str, **params: float) -> PrimitiveGoal:
    return PrimitiveGoal(kind, PICK.copy(), PLACE.copy(), **params)


def segment(trajectory, name):
    return next(s for s in trajectory.segments if s.name == name)


@pytest.mark.parametrize("speed", [0.08, 0.2, 0.5])
def test_quintic_semicircle_rest_to_rest_and_mid_speed(speed: float) -> None:
    start, end = np.array([0.4, 0.0, 0.005]), np.array([0.7, 0.1, 0.005])
    seg = semicircle_segment(start, end, speed)
    radius = 0.5 * np.linalg.norm(end - start)
    assert seg.duration_s == pytest.approx(15 * math.pi * radius / (8 * speed))
    for t, point in ((0.0, start), (seg.duration_s, end)):
        pos, vel, acc = seg.sample(t)
        np.testing.assert_allclose(pos, point, atol=1e-12)
        np.testing.assert_allclose(vel, 0.0, atol=1e-12)
        np.testing.assert_allclose(acc, 0.0, atol=1e-9)
    pos, vel, _ = seg.sample(seg.duration_s / 2)
    assert np.linalg.norm(vel) == pytest.approx(speed, rel=1e-9)
    assert pos[2] == pytest.approx(0.005 + radius)  # the apex, straight above the middle
    # the mid-point is the fastest point of the arc
    speeds = [np.linalg.norm(seg.sample(t)[1]) for t in np.linspace(0, seg.duration_s, 201)]
    assert max(speeds) == pytest.approx(speed, rel=1e-6)
    # velocity is the derivative of position (finite differences)
    t, h = 0.3 * seg.duration_s, 1e-6
    np.testing.assert_allclose((seg.sample(t + h)[0] - seg.sample(t - h)[0]) / (2 * h), seg.sample(t)[1], atol=1e-6)
    np.testing.assert_allclose((seg.sample(t + h)[1] - seg.sample(t - h)[1]) / (2 * h), seg.sample(t)[2], atol=1e-5)
    # radius stays constant: it is a semicircle
    centre = 0.5 * (start + end)
    radii = [np.linalg.norm(seg.sample(t)[0] - centre) for t in np.linspace(0, seg.duration_s, 50)]
    np.testing.assert_allclose(radii, radius, atol=1e-12)


def test_period_formula_matches_recipes_range() -> None:
    assert semicircle_period_s(0.25, 0.5) == pytest.approx(2.945, abs=1e-3)
    assert semicircle_period_s(0.25, 0.08) == pytest.approx(18.41, abs=1e-2)


@pytest.mark.parametrize("height", CFG.lift_heights_m)
def test_pick_and_place_passes_pick_and_place_and_reaches_height(height: float) -> None:
    traj = plan(goal("pick_and_place", lift_height_m=height, duration_s=12.0), CFG, WS, HOME, R_TCP_DOWN)
    names = [s.name for s in traj.segments]
    assert names == ["approach", "descend", "lift", "carry", "lower", "retreat"]
    descend, lower = segment(traj, "descend"), segment(traj, "lower")
    assert descend.event_at_end is Event.GRASP and lower.event_at_end is Event.RELEASE
    np.testing.assert_allclose(descend.sample(descend.duration_s)[0], PICK, atol=1e-9)
    np.testing.assert_allclose(lower.sample(lower.duration_s)[0], [PLACE[0], PLACE[1], CFG.grasp_height_m], atol=1e-9)
    carried = np.array([segment(traj, "carry").sample(t)[0]
                        for t in np.linspace(0, segment(traj, "carry").duration_s, 20)])
    np.testing.assert_allclose(carried[:, 2], height, atol=1e-9)
    transfer = sum(segment(traj, n).duration_s for n in ("lift", "carry", "lower"))
    assert transfer == pytest.approx(12.0)
    np.testing.assert_allclose(traj.sample(0.0)[0], HOME, atol=1e-9)


def test_drag_stays_on_the_table_for_its_duration() -> None:
    traj = plan(goal("drag", duration_s=10.0), CFG, WS, HOME, R_TCP_DOWN)
    drag = segment(traj, "drag")
    assert drag.duration_s == pytest.approx(10.0) and drag.holds_cloth
    path = np.array([drag.sample(t)[0] for t in np.linspace(0, 10.0, 50)])
    assert path[:, 2].max() <= max(PICK[2], CFG.grasp_height_m) + 1e-9
    np.testing.assert_allclose(path[-1], [PLACE[0], PLACE[1], CFG.grasp_height_m], atol=1e-9)


def test_trajectory_is_continuous() -> None:
    traj = plan(goal("pick_and_place", lift_height_m=0.3, duration_s=10.0), CFG, WS, HOME, R_TCP_DOWN)
    points = traj.positions(0.001)
    assert np.abs(np.diff(points, axis=0)).max() < 0.002  # no jumps between segments


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (PrimitiveGoal("fling", PICK, PLACE), "unknown primitive 'fling'"),
        (PrimitiveGoal("drag", np.array([0.9, 0.0, 0.0]), PLACE, duration_s=10.0), r"pick_m .* x = 0.900 m outside"),
        (PrimitiveGoal("drag", PICK, np.array([0.5, 0.5, 0.0]), duration_s=10.0), r"place_m .* \|y\| = 0.500"),
        (PrimitiveGoal("drag", np.array([np.nan, 0.0, 0.0]), PLACE, duration_s=10.0), "not finite"),
        (PrimitiveGoal("drag", PICK, PLACE, duration_s=9.0), r"duration_s = 9.0 is not one of the allowed values"),
        (PrimitiveGoal("drag", PICK, PLACE, duration_s=10.0, lift_height_m=0.2), "drag takes no lift_height_m"),
        (PrimitiveGoal("pick_and_place", PICK, PLACE, lift_height_m=0.25, duration_s=10.0), "lift_height_m = 0.25"),
        (PrimitiveGoal("dynamic", PICK, PLACE, mid_speed_mps=0.7), "mid_speed_mps = 0.7"),
        (PrimitiveGoal("dynamic", PICK, PICK + 0.01, mid_speed_mps=0.2), "semicircle needs at least"),
        (PrimitiveGoal("dynamic", PICK, PLACE, mid_speed_mps=float("inf")), "not finite"),
        (PrimitiveGoal("drag", PICK, np.array([0.719, 0.349, 0.0]), duration_s=10.0),
         r"place_m .* 0.799 m from the base axis, beyond max_reach_m = 0.78"),  # a main-job goal
    ],
)
def test_bad_goals_are_rejected_with_the_reason(bad: PrimitiveGoal, message: str) -> None:
    with pytest.raises(GoalError, match=message):
        validate(bad, CFG, WS)
    with pytest.raises(GoalError):
        plan(bad, CFG, WS, HOME, R_TCP_DOWN)


def test_semicircle_too_tall_for_the_workspace_is_rejected() -> None:
    ws = dataclasses.replace(WS, z_max_m=0.12)
    with pytest.raises(GoalError, match="above the workspace's z_max"):
        validate(goal("dynamic", mid_speed_mps=0.2), CFG, ws)


def test_config_rejects_bad_sets() -> None:
    with pytest.raises(ValueError, match="lift_heights_m"):
        PrimitiveConfig(lift_heights_m=(0.3, 0.1))
    with pytest.raises(ValueError, match="durations_s"):
        PrimitiveConfig(durations_s=())
    with pytest.raises(ValueError, match="mid_speeds_mps"):
        PrimitiveConfig(mid_speeds_mps=(0.0, 0.1))


def test_a_bad_goal_executes_nothing() -> None:
    cfg = SimConfig(physics=PhysicsConfig(grid_per_edge=8))
    cloth = ClothParams(0.4, 0.4, 0.2, 30.0, 0.15, 0.03, 0.8)
    with ClothWorld(cfg) as world:
        world.reset(cloth)
        executor = FastExecutor(world, CFG, WS)
        before, t0 = world.vertices(), world.time_s
        with pytest.raises(GoalError):
            executor.run(PrimitiveGoal("drag", np.array([0.2, 0.0, 0.0]), PLACE, duration_s=10.0))
        assert world.time_s == t0
        np.testing.assert_array_equal(world.vertices(), before)


def test_executed_primitive_moves_the_cloth_where_asked() -> None:
    cfg = SimConfig()
    cloth = ClothParams(0.4, 0.4, 0.2, 30.0, 0.15, 0.03, 0.8)
    fast = dataclasses.replace(CFG, durations_s=(3.0,))
    with ClothWorld(cfg) as world:
        world.reset(cloth)
        corner = world.vertices()[0].copy()  # (-0.2, -0.2) from the centre
        place = corner + np.array([0.2, 0.2, 0.0])  # fold the corner onto the centre
        result = FastExecutor(world, fast, WS).run(
            PrimitiveGoal("pick_and_place", corner, place, lift_height_m=0.1, duration_s=3.0))
        assert result.grasp_success and result.grasped_vertex == 0
        moved = world.vertices()[0]
        assert np.linalg.norm(moved[:2] - place[:2]) < 0.03, moved
        assert result.failure is None and result.sim_duration_s > 3.0
        # a corner folded onto the centre covers an eighth of the cloth twice: coverage about 0.875
        assert result.coverage_before == pytest.approx(1.0, abs=0.01)
        assert result.coverage_after == pytest.approx(0.875, abs=0.04)


def test_primitives_yaml_loads_and_rejects_unknown_keys(tmp_path) -> None:
    from qdp_common.config import ConfigError
    from qdp_primitives.core.load import PrimitivesNodeConfig, load_primitives_config

    assert load_primitives_config() == PrimitivesNodeConfig()
    bad = tmp_path / "p.yaml"
    bad.write_text("primitives_node:\n  ros__parameters:\n    primitives:\n      lift_height_m: [0.1]\n")
    with pytest.raises(ConfigError, match="unknown key.*lift_height_m"):
        load_primitives_config(bad)
    bad.write_text("primitives_node:\n  ros__parameters:\n    primitives:\n      lift_heights_m: [0.1, -0.2]\n")
    with pytest.raises(ConfigError, match="lift_heights_m"):
        load_primitives_config(bad)


@pytest.mark.parametrize("gap_m", [0.0, 0.005, 0.017, 0.05])
def test_pick_and_place_next_to_its_pick_still_takes_exactly_its_duration(gap_m: float) -> None:
    """A place beside the pick leaves the carry leg almost no length; it still gets a feasible time
    (regression: a 1.7 cm carry was given 0.21 s where the limits need 0.24 s, and planning raised)."""
    from qdp_primitives.core.load import load_primitives_config

    config = load_primitives_config().primitives
    goal = PrimitiveGoal("pick_and_place", np.array([0.5, 0.0, 0.01]), np.array([0.5 + gap_m, 0.0, 0.0]),
                         lift_height_m=0.5, duration_s=10.0)
    trajectory = plan(goal, config, Workspace(), np.array(HOME_TCP_M), R_TCP_DOWN)
    legs = {s.name: s.duration_s for s in trajectory.segments}
    assert legs["lift"] + legs["carry"] + legs["lower"] == pytest.approx(10.0, abs=1e-9)
    end, _, _ = [s for s in trajectory.segments if s.name == "lower"][0].sample(legs["lower"])
    assert end[:2] == pytest.approx([0.5 + gap_m, 0.0], abs=1e-9)


def test_clip_xy_keeps_a_point_inside_the_box_and_the_reach() -> None:
    for x, y in [(0.9, 0.5), (0.72, -0.35), (0.1, 0.0), (0.5, 0.1)]:
        cx, cy = WS.clip_xy(x, y)
        assert WS.contains(np.array([cx, cy, 0.0]))
    assert WS.clip_xy(0.5, 0.1) == (0.5, 0.1)
    assert np.hypot(*WS.clip_xy(0.72, 0.35)) == pytest.approx(WS.max_reach_m)


def test_edge_distance_is_the_distance_to_the_nearest_side_or_the_reach_circle() -> None:
    x = np.array([0.51, 0.31, 0.51, 0.705, 0.2])
    y = np.array([0.0, 0.0, -0.33, 0.325, 0.0])
    d = WS.edge_distance_xy(x, y)
    assert d[0] == pytest.approx(0.21)  # the far side x = 0.72
    assert d[1] == pytest.approx(0.01)  # the near side x = 0.30
    assert d[2] == pytest.approx(0.02)  # the side y = -0.35
    assert d[3] == pytest.approx(WS.max_reach_m - np.hypot(0.705, 0.325))  # the reach circle, nearer than the sides
    assert d[3] < 0.005
    assert d[4] < 0  # outside: x < 0.30
    # Brute force on a fine grid: the distance to the nearest reachable-region edge point found by sampling.
    gx, gy = np.meshgrid(np.linspace(0.25, 0.8, 221), np.linspace(-0.4, 0.4, 321))
    inside = WS.reachable_xy(gx, gy)
    edge = inside & ~(np.roll(inside, 1, 0) & np.roll(inside, -1, 0) & np.roll(inside, 1, 1) & np.roll(inside, -1, 1))
    ex, ey = gx[edge], gy[edge]
    for px, py in [(0.5, 0.1), (0.65, 0.3), (0.4, -0.2)]:
        sampled = np.min(np.hypot(ex - px, ey - py))
        assert WS.edge_distance_xy(px, py) == pytest.approx(sampled, abs=0.004)


def test_goal_problem_says_what_plan_would_refuse() -> None:
    from qdp_primitives.core.primitives import goal_problem

    assert goal_problem(goal("dynamic", mid_speed_mps=0.2), CFG, WS, HOME) is None
    assert goal_problem(goal("dynamic", mid_speed_mps=0.2), CFG, WS) is None  # approach from above the pick
    assert "unknown primitive" in goal_problem(PrimitiveGoal("fold", PICK, PLACE), CFG, WS)
    # A place on the reach limit passes the endpoint check, but the planned motion ends a hair beyond it.
    edge = PrimitiveGoal("dynamic", np.array([0.604, -0.246, 0.037]), np.array([0.71, -0.321, 0.0]), mid_speed_mps=0.3)
    validate(edge, CFG, WS)
    assert "the planned motion leaves the workspace" in goal_problem(edge, CFG, WS)
