"""Joint limits: the repulsion inside a limit's zone, the directional check inside the margin, the joint-space
law, and the move out of the margin before a primitive (regression: the node graph's main job left the elbow,
joint 4, at -0.119 rad, inside the 0.05 rad margin of its -0.0698 rad limit, and every later goal failed)."""

from __future__ import annotations

from collections.abc import Iterator
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from qdp_common.workspace import Workspace
from qdp_franka_sim.core.config import ClothParams
from qdp_franka_sim.core.panda import HOME_Q
from qdp_franka_sim.core.world import ClothWorld
from qdp_primitives.core.executor import ARM_TIME_STEP_S, ArmExecutor
from qdp_primitives.core.impedance import CartesianImpedanceController, ImpedanceConfig, JointLimitError
from qdp_primitives.core.in_process import RunListener, run_in_world
from qdp_primitives.core.primitives import PrimitiveConfig, PrimitiveGoal
from qdp_primitives.core.stepper import PrimitiveRun, Torque, joint_move_home

from arm_util import arm_world, impedance_controller

Q_HOME = np.array(HOME_Q)
# Where goal 9 of the main job's bag left the arm (stretched over the far corner), elbow at -0.119 rad.
Q_STUCK = np.array([0.4513, 1.5229, -0.0091, -0.119, 0.0086, 1.6453, 1.2356])
ELBOW = 3
TOKEN_CLOTH = ClothParams(width_m=0.2, length_m=0.2, mass_kg=0.2, stretch_stiffness=30.0, bend_stiffness=5.0,
                          damping=0.03, friction=0.8)
# Nothing to grasp near the pick: the grasp misses, the run goes up and home (a short primitive).
MISSED_GRASP = PrimitiveGoal("dynamic", np.array([0.32, -0.33, 0.0]), np.array([0.45, -0.33, 0.0]), mid_speed_mps=0.5)


def with_elbow(value_rad: float, q: np.ndarray = Q_HOME) -> np.ndarray:
    q = q.copy()
    q[ELBOW] = value_rad
    return q


def upper(c: CartesianImpedanceController, joint: int) -> float:
    return float(c.model.upperPositionLimit[joint])


# --- config ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("field", "value", "allowed"), [
    ("joint_limit_zone_rad", 0.04, "at least joint_limit_margin_rad"),
    ("joint_limit_stiffness_nm_per_rad", -1.0, "[0.0, 2000.0]"),
    ("joint_tracking_bandwidth_rad_s", 0.0, "[1.0, 50.0]"),
])
def test_limit_config_rejects_out_of_range_values(field: str, value: float, allowed: str) -> None:
    with pytest.raises(ValueError, match=field) as info:
        ImpedanceConfig(**{field: value})  # type: ignore[arg-type]
    assert allowed in str(info.value)


# --- repulsion ----------------------------------------------------------------------------------------
def test_in_the_zone_a_spring_pushes_the_joint_away_from_its_limit() -> None:
    # At rest on target with the posture captured there, tau = g + K_l (zone - distance), only on that joint.
    c = impedance_controller(dt_s=0.1)  # 100 N m per step: no rate limiting
    q = with_elbow(upper(c, ELBOW) - 0.07)  # 0.07 rad from the limit: in the 0.15 rad zone, outside the margin
    c.reset(q)
    p, R = c.tcp_pose(q)
    tau = c.compute(q, np.zeros(7), p, None, None, R)
    expected = np.zeros(7)
    expected[ELBOW] = -c.config.joint_limit_stiffness_nm_per_rad * (0.15 - 0.07)  # -24 N m: away from the upper limit
    np.testing.assert_allclose(tau - c.gravity_torque(q), expected, atol=1e-9)
    q_free = with_elbow(upper(c, ELBOW) - 0.16)  # outside the zone: no repulsion
    c.reset(q_free)
    p, R = c.tcp_pose(q_free)
    np.testing.assert_allclose(c.compute(q_free, np.zeros(7), p, None, None, R), c.gravity_torque(q_free), atol=1e-9)


def test_the_repulsion_stays_within_the_torque_and_rate_limits() -> None:
    c = impedance_controller(Q_HOME, joint_limit_stiffness_nm_per_rad=2000.0)
    q = Q_HOME.copy()
    q[5] = c.model.lowerPositionLimit[5] + 0.06  # wrist (12 N m) and elbow (87 N m) deep in their zones
    q[ELBOW] = upper(c, ELBOW) - 0.06
    p, R = c.tcp_pose(q)
    limits = np.array(c.config.torque_limits_nm)
    prev = c.gravity_torque(Q_HOME)  # reset(Q_HOME): the rate limit starts from there
    for _ in range(300):
        tau = c.compute(q, np.zeros(7), p, None, None, R)
        assert np.all(np.abs(tau) <= limits + 1e-12)
        assert np.all(np.abs(tau - prev) <= 1.0 + 1e-9)  # 1000 N m/s at 1 ms
        prev = tau
    assert tau[5] == pytest.approx(12.0) and tau[ELBOW] == pytest.approx(-87.0)  # saturated, pushing away


# --- the directional check ------------------------------------------------------------------------------
def test_inside_the_margin_only_motion_towards_the_limit_is_refused() -> None:
    q = with_elbow(-0.119)  # inside the margin of the elbow's upper limit (-0.0698 rad)
    c = impedance_controller(q)
    p, R = c.tcp_pose(q)
    tau = c.compute(q, np.zeros(7), p, None, None, R)  # at rest: accepted, pushed out of the margin
    assert tau[ELBOW] < c.gravity_torque(q)[ELBOW]
    away = np.zeros(7)
    away[ELBOW] = -0.2
    c.compute(q, away, p, None, None, R)  # leaving: accepted
    with pytest.raises(JointLimitError, match=r"joint 4 is at -0.1190 rad.*towards the limit at 0\.\d+ rad/s"):
        c.compute(q, -away, p, None, None, R)  # 0.2 rad/s towards the limit: one step cannot stop it


def test_the_check_still_catches_a_joint_driven_into_its_limit_in_the_simulator(world: ClothWorld) -> None:
    # A joint-space reference running the elbow out past its limit at 1.5 rad/s: the step that would carry it
    # on inside the margin is refused, before the joint reaches the limit, with the repulsion on and off (on,
    # the spring holds back a slower reference in the zone, outside the margin, for seconds).
    for stiffness in (0.0, ImpedanceConfig().joint_limit_stiffness_nm_per_rad):
        world.reset(TOKEN_CLOTH)
        panda = world.panda
        assert panda is not None
        c = impedance_controller(Q_HOME, joint_limit_stiffness_nm_per_rad=stiffness)
        speed = np.zeros(7)
        speed[ELBOW] = 1.5

        def drive(i: int, panda=panda, c=c, speed=speed) -> None:
            js = panda.joint_state()
            t = (i + 1) * ARM_TIME_STEP_S
            panda.apply_torques(c.joint_torque(js.q_rad, js.dq_rad_s, Q_HOME + speed * t, speed, np.zeros(7)))

        with pytest.raises(JointLimitError, match="joint 4 .*towards the limit"):
            world.step(round(6.0 / ARM_TIME_STEP_S), drive)
        q4 = panda.joint_state().q_rad[ELBOW]
        assert upper(c, ELBOW) - c.config.joint_limit_margin_rad < q4 < upper(c, ELBOW), (stiffness, q4)


# --- the joint-space law ----------------------------------------------------------------------------------
def test_joint_torque_on_its_reference_is_inverse_dynamics() -> None:
    q = np.array([0.3, -0.4, -0.2, -2.0, 0.25, 1.9, 0.4])
    dq = np.array([0.2, -0.1, 0.3, 0.2, -0.4, 0.1, 0.5])
    ddq = np.array([0.5, -1.0, 0.2, 1.0, 0.3, -0.5, 1.0])
    c = impedance_controller(q, dt_s=0.1)
    tau = c.joint_torque(q, dq, q, dq, ddq)
    np.testing.assert_allclose(tau, pin.rnea(c.model, c.model.createData(), q, dq, ddq), atol=1e-9)
    behind = c.joint_torque(q, np.zeros(7), q + 0.01, np.zeros(7), np.zeros(7))  # pulled towards the reference
    acc = pin.aba(c.model, c.model.createData(), q, np.zeros(7), behind)
    np.testing.assert_allclose(acc, np.full(7, c.config.joint_tracking_bandwidth_rad_s**2 * 0.01), atol=1e-9)


def test_joint_move_home_is_rest_to_rest_within_its_speed() -> None:
    move = joint_move_home("recover", Q_STUCK)
    np.testing.assert_allclose(move.sample(0.0)[0], Q_STUCK)
    q_end, dq_end, ddq_end = move.sample(move.duration_s)
    np.testing.assert_allclose(q_end, Q_HOME, atol=1e-12)
    assert np.abs(dq_end).max() < 1e-9 and np.abs(ddq_end).max() < 1e-9
    peak = max(np.abs(move.sample(t)[1]).max() for t in np.linspace(0.0, move.duration_s, 200))
    assert 0.9 < peak <= 1.0 + 1e-9  # JOINT_MOVE_SPEED_RAD_S in the joint that moves farthest (q2, 2.3 rad)


# --- the move out of the margin before a primitive ----------------------------------------------------------
@pytest.fixture(scope="module")
def world() -> Iterator[ClothWorld]:
    with arm_world(4) as w:
        yield w


def stuck_world(world: ClothWorld) -> ClothWorld:
    world.reset(TOKEN_CLOTH)
    assert world.panda is not None
    world.panda.reset(Q_STUCK)
    return world


def test_a_goal_starting_inside_the_margin_first_moves_the_arm_home(world: ClothWorld) -> None:
    panda = stuck_world(world).panda
    c = impedance_controller()
    run = PrimitiveRun(MISSED_GRASP, PrimitiveConfig(), Workspace(), c, panda.joint_state().q_rad)
    assert run.recovery is not None  # planned from the ready pose, not from the stretched arm
    np.testing.assert_allclose(run.trajectory.segments[0].sample(0.0)[0], c.tcp_pose(Q_HOME)[0], atol=1e-9)
    js = panda.joint_state()
    request = run.start(js.q_rad, js.dq_rad_s)
    elbow = [js.q_rad[ELBOW]]
    while run.stats.phase == "recover":
        assert isinstance(request, Torque)
        panda.apply_torques(request.torque_nm)
        world.step(1)
        js = panda.joint_state()
        elbow.append(js.q_rad[ELBOW])
        request = run.send_state(js.q_rad, js.dq_rad_s)
    assert run.stats.failure is None and run.stats.phase == "approach"
    assert np.abs(js.q_rad - Q_HOME).max() < 0.01  # at the ready posture, the elbow far outside its zone
    assert max(elbow) <= elbow[0] + 1e-9  # the elbow never came closer to its limit than where it started


@pytest.mark.slow
def test_from_inside_the_margin_the_primitive_runs_and_ends_at_home(world: ClothWorld) -> None:
    panda = stuck_world(world).panda
    c = impedance_controller()
    run = PrimitiveRun(MISSED_GRASP, PrimitiveConfig(), Workspace(), c, panda.joint_state().q_rad)
    missing = SimpleNamespace(grasp=lambda: SimpleNamespace(success=False), release=lambda: None)  # no cloth there
    stats = run_in_world(run, world, missing)
    assert stats.failure is None and stats.progress == 1.0
    assert {"recover", "approach", "retreat", "home"} <= set(stats.steps_per_phase)
    assert np.abs(panda.joint_state().q_rad - Q_HOME).max() < 0.01


@pytest.mark.slow
def test_a_place_beyond_reach_at_the_far_corner_still_ends_at_home(world: ClothWorld) -> None:
    # Regression (the main job's goal 9): lowering to a place the hand cannot reach pointing down (0.80 m from
    # the base) pulls the elbow through its singularity into the zone; a straight TCP line home from there
    # needed the elbow beyond its limit and aborted. The joint-space move home does not. (The default workspace
    # now rejects such a place, max_reach_m = 0.78; this one allows it, to keep the arm's side covered.)
    world.reset(TOKEN_CLOTH)
    panda = world.panda
    assert panda is not None
    c = impedance_controller()
    goal = PrimitiveGoal("pick_and_place", np.array([0.69, 0.315, 0.0]), np.array([0.72, 0.35, 0.0]), 0.2, 10.0)
    run = PrimitiveRun(goal, PrimitiveConfig(), Workspace(max_reach_m=0.85), c, panda.joint_state().q_rad)

    class Elbow(RunListener):
        highest_rad = -np.inf

        def on_state(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> None:
            self.highest_rad = max(self.highest_rad, float(q_rad[ELBOW]))

    # carry as if holding the cloth, so that the place is reached
    holding = SimpleNamespace(grasp=lambda: SimpleNamespace(success=True), release=lambda: None)
    elbow = Elbow()
    run_in_world(run, world, holding, elbow)
    assert elbow.highest_rad > upper(c, ELBOW) - c.config.joint_limit_zone_rad  # the elbow did enter the zone
    assert run.stats.failure is None
    assert np.abs(panda.joint_state().q_rad - Q_HOME).max() < 0.01


@pytest.mark.slow
def test_the_arm_executor_recovers_before_planning(world: ClothWorld) -> None:
    stuck_world(world)
    executor = ArmExecutor(world, PrimitiveConfig(settle_s=0.2), Workspace())
    corner = world.vertices()[0].copy()
    result = executor.run(PrimitiveGoal("dynamic", corner, corner + np.array([0.1, 0.0, 0.0]), mid_speed_mps=0.5))
    assert result.failure is None and result.grasp_success and "recover" in result.phase_wall_s
    assert world.panda is not None
    q4 = world.panda.joint_state().q_rad[ELBOW]
    assert q4 < upper(executor.controller, ELBOW) - executor.controller.config.joint_limit_zone_rad
