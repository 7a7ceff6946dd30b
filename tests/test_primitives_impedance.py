"""qdp_primitives.core.impedance: the Cartesian impedance law against Pinocchio, its limits and errors,
and the closed loop on the simulated Panda."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np
import pinocchio as pin
import pytest

from qdp_franka_sim.core.config import ClothParams
from qdp_franka_sim.core.panda import FINGER_OPEN_M, HOME_Q
from qdp_franka_sim.core.world import ClothWorld
from qdp_primitives.core.impedance import (
    FINGER_LOCK_M,
    CartesianImpedanceController,
    ImpedanceConfig,
    JointLimitError,
    TrackingError,
)
from qdp_primitives.core.trajectory import Segment, line_segment

from arm_util import ARM_TIME_STEP_S, arm_world, impedance_controller

Q_HOME = np.array(HOME_Q)
# A second posture, away from home and from every limit: the tests must not depend on a special pose.
Q_OTHER = np.array([0.3, -0.4, -0.2, -2.0, 0.25, 1.9, 0.4])
TOKEN_CLOTH = ClothParams(width_m=0.5, length_m=0.5, mass_kg=0.2, stretch_stiffness=30.0, bend_stiffness=5.0,
                          damping=0.03, friction=0.8)


def controller(q: np.ndarray = Q_HOME, dt_s: float = 0.1, **overrides: object) -> CartesianImpedanceController:
    """A controller reset at q. dt_s 0.1 lets the rate limit pass 100 N m per call, so single calls show
    the unlimited law (tests of the limits use 1 ms)."""
    return impedance_controller(q, dt_s, **overrides)


def rot(axis: str, angle_rad: float) -> np.ndarray:
    return pin.utils.rotate(axis, angle_rad)


def task_wrench(c: CartesianImpedanceController, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """(6,) world-aligned wrench F [N, N m] with tau = J^T F + C dq + g (valid while the posture term is zero)."""
    data = c.model.createData()
    nle = pin.nonLinearEffects(c.model, data, q, dq)
    jac = pin.computeFrameJacobian(c.model, data, q, c.model.getFrameId("panda_hand_tcp"), pin.LOCAL_WORLD_ALIGNED)
    return np.linalg.lstsq(jac.T, tau - nle, rcond=None)[0]


def tcp_acceleration(c: CartesianImpedanceController, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """(6,) world-aligned TCP acceleration [m/s^2, rad/s^2] the torques produce (Pinocchio's forward dynamics)."""
    model, data = c.model, c.model.createData()
    ddq = pin.aba(model, data, q, dq, tau)
    pin.forwardKinematics(model, data, q, dq, ddq)
    fid = model.getFrameId("panda_hand_tcp")
    return pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector


# --- config -------------------------------------------------------------------------------------------
def test_config_defaults_are_the_documented_ones() -> None:
    cfg = ImpedanceConfig()
    assert cfg.translational_stiffness_n_per_m == 1500.0 and cfg.rotational_stiffness_nm_per_rad == 100.0
    assert cfg.damping_ratio == 1.0 and cfg.nullspace_stiffness == 10.0 and cfg.acceleration_feedforward
    assert cfg.bias_acceleration_compensation and cfg.mass_scaled_damping
    assert cfg.torque_limits_nm == (87, 87, 87, 87, 12, 12, 12) and cfg.torque_rate_limit_nm_per_s == 1000.0
    assert cfg.max_tracking_error_m == 0.05 and cfg.joint_limit_margin_rad == 0.05


@pytest.mark.parametrize(("field", "value", "allowed"), [
    ("translational_stiffness_n_per_m", 5.0, "[10.0, 5000.0]"),
    ("translational_stiffness_n_per_m", float("nan"), "[10.0, 5000.0]"),
    ("rotational_stiffness_nm_per_rad", 301.0, "[1.0, 300.0]"),
    ("damping_ratio", 0.05, "[0.1, 3.0]"),
    ("nullspace_stiffness", -1.0, "[0.0, 100.0]"),
    ("max_tracking_error_m", 0.0, "[0.001, 0.5]"),
    ("torque_rate_limit_nm_per_s", 0.0, "[1.0, 10000.0]"),
    ("joint_limit_margin_rad", 1.0, "[0.0, 0.5]"),
    ("acceleration_feedforward", 1, "a bool"),
    ("torque_limits_nm", (87, 87, 87, 87, 12, 12, 13), "(0, 12.0]"),
    ("torque_limits_nm", (87, 87), "7 values"),
])
def test_config_rejects_out_of_range_values_naming_field_and_range(field: str, value: object, allowed: str) -> None:
    with pytest.raises(ValueError, match=field) as info:
        ImpedanceConfig(**{field: value})  # type: ignore[arg-type]
    assert allowed in str(info.value)


def test_config_is_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        ImpedanceConfig().damping_ratio = 2.0  # type: ignore[misc]


# --- the model ----------------------------------------------------------------------------------------
def test_reduced_model_matches_the_full_panda_and_the_sim_fingers() -> None:
    import example_robot_data

    assert FINGER_LOCK_M == FINGER_OPEN_M  # the fingers are locked where the simulator holds them
    full = example_robot_data.load("panda")
    c = controller()
    assert c.model.nq == c.model.nv == 7
    for q in (Q_HOME, Q_OTHER):
        q_full = np.r_[q, FINGER_LOCK_M, FINGER_LOCK_M]
        p, R = c.tcp_pose(q)
        ref = full.framePlacement(q_full, full.model.getFrameId("panda_hand_tcp"))
        np.testing.assert_allclose(p, ref.translation, atol=1e-12)
        np.testing.assert_allclose(R, ref.rotation, atol=1e-12)
        g_full = pin.computeGeneralizedGravity(full.model, full.data, q_full)[:7]
        np.testing.assert_allclose(c.gravity_torque(q), g_full, atol=1e-9)


# --- the law ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("q", [Q_HOME, Q_OTHER])
def test_at_rest_at_the_equilibrium_the_torque_is_gravity(q: np.ndarray) -> None:
    c = controller(q, dt_s=0.001)
    p, R = c.tcp_pose(q)
    tau = c.compute(q, np.zeros(7), p, np.zeros(3), np.zeros(3), R)
    g = pin.computeGeneralizedGravity(c.model, c.model.createData(), q)
    np.testing.assert_allclose(tau, g, atol=1e-6)
    assert np.abs(g).max() > 10.0  # a real load, not a trivially zero torque
    assert c.last_position_error_m < 1e-12


def test_unit_mass_damping_gains_are_two_zeta_sqrt_k() -> None:
    cfg = ImpedanceConfig()
    assert cfg.translational_damping_unit_mass_n_s_per_m == pytest.approx(2.0 * np.sqrt(1500.0))
    assert cfg.rotational_damping_unit_mass_nm_s_per_rad == pytest.approx(2.0 * np.sqrt(100.0))
    half = ImpedanceConfig(translational_stiffness_n_per_m=400.0, damping_ratio=0.5)
    assert half.translational_damping_unit_mass_n_s_per_m == pytest.approx(20.0)


@pytest.mark.parametrize("mass_scaled", [True, False])
@pytest.mark.parametrize("zeta", [1.0, 0.5])
def test_wrench_of_a_moving_tcp_is_minus_d_times_its_velocity(zeta: float, mass_scaled: bool) -> None:
    # Recover F from tau = J^T F + nle (nullspace and bias term off) and compare with -D v, v = J dq, where
    # D_i = 2 zeta sqrt(K_i Lambda_ii) (mass-scaled) or 2 zeta sqrt(K_i) (unit-mass convention).
    c = controller(Q_OTHER, nullspace_stiffness=0.0, damping_ratio=zeta, bias_acceleration_compensation=False,
                   mass_scaled_damping=mass_scaled)
    dq = np.random.default_rng(0).uniform(-0.2, 0.2, 7)
    p, R = c.tcp_pose(Q_OTHER)
    tau = c.compute(Q_OTHER, dq, p, np.zeros(3), np.zeros(3), R)
    data = c.model.createData()
    jac = pin.computeFrameJacobian(c.model, data, Q_OTHER, c.model.getFrameId("panda_hand_tcp"),
                                   pin.LOCAL_WORLD_ALIGNED)
    k = np.r_[[c.config.translational_stiffness_n_per_m] * 3, [c.config.rotational_stiffness_nm_per_rad] * 3]
    lam = np.linalg.inv(jac @ np.linalg.inv(pin.crba(c.model, data, Q_OTHER)) @ jac.T)
    d = 2.0 * zeta * np.sqrt(k * (np.diag(lam) if mass_scaled else 1.0))
    np.testing.assert_allclose(task_wrench(c, Q_OTHER, dq, tau), -d * (jac @ dq), rtol=1e-5, atol=1e-6)
    assert np.abs(jac @ dq)[:3].max() > 0.05  # m/s: a real velocity to damp


@pytest.mark.parametrize(("axis", "index"), [("x", 3), ("y", 4), ("z", 5)])
@pytest.mark.parametrize("q", [Q_HOME, Q_OTHER])
def test_orientation_error_turns_the_tcp_towards_the_target(axis: str, index: int, q: np.ndarray) -> None:
    c = controller(q)
    p, R = c.tcp_pose(q)
    R_des = rot(axis, 0.05) @ R  # the target is the TCP turned by +0.05 rad about the world axis
    tau = c.compute(q, np.zeros(7), p, np.zeros(3), np.zeros(3), R_des)
    expected = np.zeros(6)
    expected[index] = c.config.rotational_stiffness_nm_per_rad * 0.05
    np.testing.assert_allclose(task_wrench(c, q, np.zeros(7), tau), expected, atol=1e-6)  # a pure torque about it
    assert tcp_acceleration(c, q, np.zeros(7), tau)[index] > 0.0  # and the TCP starts turning that way


def test_orientation_error_takes_the_shorter_way_round() -> None:
    # R_des turned by pi + 0.2 about +z is the same as turned by pi - 0.2 about -z: turn about -z.
    c = controller()
    p, R = c.tcp_pose(Q_HOME)
    tau = c.compute(Q_HOME, np.zeros(7), p, np.zeros(3), np.zeros(3), rot("z", np.pi + 0.2) @ R)
    assert tcp_acceleration(c, Q_HOME, np.zeros(7), tau)[5] < 0.0


def test_position_error_and_feedforward_accelerate_the_tcp_as_asked() -> None:
    c = controller(Q_OTHER)
    p, R = c.tcp_pose(Q_OTHER)
    a_des = np.array([0.3, -0.5, 0.8])
    tau = c.compute(Q_OTHER, np.zeros(7), p, np.zeros(3), a_des, R)
    np.testing.assert_allclose(tcp_acceleration(c, Q_OTHER, np.zeros(7), tau), np.r_[a_des, 0, 0, 0], atol=1e-4)
    c_no_ff = controller(Q_OTHER, acceleration_feedforward=False)
    tau_no_ff = c_no_ff.compute(Q_OTHER, np.zeros(7), p + [0.0, 0.0, 0.01], np.zeros(3), a_des, R)
    wrench = task_wrench(c_no_ff, Q_OTHER, np.zeros(7), tau_no_ff)
    np.testing.assert_allclose(wrench, [0.0, 0.0, 15.0, 0.0, 0.0, 0.0], atol=1e-6)  # K e only, a_des ignored


@pytest.mark.parametrize("q", [Q_HOME, Q_OTHER])
def test_a_tcp_moving_on_target_keeps_its_velocity_only_with_the_bias_term(q: np.ndarray) -> None:
    # On target (e = 0, v = v_des, a_des = 0) the TCP must not accelerate, but the joint velocities alone curve
    # its path (dJ/dt dq) unless the bias term cancels them. Rotation is made nearly free (K_rot 1, zeta 0.1)
    # because the target's angular velocity is zero: its small damping wrench is accounted for exactly.
    dq = np.array([0.6, -0.5, 0.5, 0.7, -0.6, 0.5, 0.4])
    accelerations = {}
    for compensate in (True, False):
        c = controller(q, bias_acceleration_compensation=compensate, rotational_stiffness_nm_per_rad=1.0,
                       damping_ratio=0.1, nullspace_stiffness=0.0, mass_scaled_damping=False)
        p, R = c.tcp_pose(q)
        data = c.model.createData()
        jac = pin.computeFrameJacobian(c.model, data, q, c.model.getFrameId("panda_hand_tcp"), pin.LOCAL_WORLD_ALIGNED)
        twist = jac @ dq
        tau = c.compute(q, dq, p, twist[:3], np.zeros(3), R)
        lam_inv = jac @ pin.computeMinverse(c.model, data, q) @ jac.T
        damping_only = lam_inv @ np.r_[0.0, 0.0, 0.0, -c.config.rotational_damping_unit_mass_nm_s_per_rad * twist[3:]]
        accelerations[compensate] = tcp_acceleration(c, q, dq, tau) - damping_only
    np.testing.assert_allclose(accelerations[True], np.zeros(6), atol=1e-4)
    assert np.linalg.norm(accelerations[False][:3]) > 0.2  # m/s^2: uncompensated, the TCP curves off its line


def test_nullspace_posture_term_leaves_the_tcp_alone() -> None:
    c = controller(Q_HOME, nullspace_stiffness=50.0)
    q = Q_HOME + np.array([0.2, 0.0, -0.2, 0.0, 0.2, 0.0, 0.3])  # away from the posture captured at reset
    p, R = c.tcp_pose(q)
    tau = c.compute(q, np.zeros(7), p, np.zeros(3), np.zeros(3), R)
    g = c.gravity_torque(q)
    assert np.abs(tau - g).max() > 1.0  # the posture term acts on the joints ...
    np.testing.assert_allclose(tcp_acceleration(c, q, np.zeros(7), tau), np.zeros(6), atol=1e-4)  # ... not the TCP


# --- limits -------------------------------------------------------------------------------------------
def test_a_huge_error_saturates_every_joint_and_the_rate_limit_holds() -> None:
    c = controller(Q_HOME, dt_s=0.001, translational_stiffness_n_per_m=5000.0, rotational_stiffness_nm_per_rad=300.0,
                   max_tracking_error_m=0.5)
    limits = np.array(c.config.torque_limits_nm)
    step = c.config.torque_rate_limit_nm_per_s * c.dt_s
    p, R = c.tcp_pose(Q_HOME)
    p_des, R_des = p + [0.27, 0.27, -0.27], rot("z", 1.5) @ rot("x", 1.0) @ R  # 0.47 m and 1.8 rad off
    prev = c.gravity_torque(Q_HOME)
    for _ in range(200):
        tau = c.compute(Q_HOME, np.zeros(7), p_des, np.zeros(3), np.zeros(3), R_des)
        assert np.all(np.abs(tau) <= limits + 1e-12)
        assert np.all(np.abs(tau - prev) <= step + 1e-9)
        prev = tau
    np.testing.assert_allclose(np.abs(tau), limits)  # every joint ends at its limit


def test_the_rate_limit_ramps_a_sudden_demand() -> None:
    c = controller(Q_HOME, dt_s=0.001)
    p, R = c.tcp_pose(Q_HOME)
    g = c.gravity_torque(Q_HOME)
    taus = [c.compute(Q_HOME, np.zeros(7), p + [0.0, 0.0, 0.03], None, None, R) for _ in range(3)]
    change = np.abs(np.diff(np.array([g, *taus]), axis=0)).max(axis=1)
    np.testing.assert_allclose(change, 1.0)  # 1000 N m/s at 1 ms: exactly 1 N m per step on the busiest joint


def test_configured_torque_limits_are_respected() -> None:
    c = controller(Q_HOME, torque_limits_nm=(20.0, 20.0, 20.0, 30.0, 5.0, 5.0, 5.0), max_tracking_error_m=0.5)
    p, R = c.tcp_pose(Q_HOME)
    for _ in range(3):
        tau = c.compute(Q_HOME, np.zeros(7), p + [0.3, 0.0, -0.2], None, None, rot("z", 1.0) @ R)
    assert np.all(np.abs(tau) <= np.array(c.config.torque_limits_nm) + 1e-12)
    assert abs(tau[3]) == pytest.approx(30.0)


# --- errors -------------------------------------------------------------------------------------------
def test_tracking_error_says_how_far_and_what_to_do() -> None:
    c = controller()
    p, R = c.tcp_pose(Q_HOME)
    c.compute(Q_HOME, np.zeros(7), p + [0.0, 0.049, 0.0], None, None, R)  # inside the 50 mm bound: fine
    with pytest.raises(TrackingError) as info:
        c.compute(Q_HOME, np.zeros(7), p + [0.0, 0.06, 0.08], None, None, R)
    message = str(info.value)
    assert "100.0 mm" in message and "max_tracking_error_m = 50.0 mm" in message and "hold" in message
    assert isinstance(info.value, RuntimeError)
    assert c.last_position_error_m == pytest.approx(0.1)


@pytest.mark.parametrize(("joint", "value"), [(4, -0.05), (4, -0.065), (1, 2.9), (6, -0.03)])
def test_joint_limit_error_names_the_joint_and_its_limits(joint: int, value: float) -> None:
    # Beyond the limit itself every step is refused (inside the margin only motion towards it: see
    # test_primitives_joint_limits.py).
    c = controller()
    p, R = c.tcp_pose(Q_HOME)
    q = Q_HOME.copy()
    q[joint - 1] = value
    with pytest.raises(JointLimitError, match=rf"joint {joint} is at {value:.4f} rad.*limits \[") as info:
        c.compute(q, np.zeros(7), p, None, None, R)
    assert "joint_limit_margin_rad" in str(info.value) and "beyond the limit itself" in str(info.value)


def test_a_posture_just_outside_the_margin_is_accepted() -> None:
    c = controller()
    q = Q_HOME.copy()
    q[3] = c.model.upperPositionLimit[3] - 0.06  # 0.06 rad from the limit, margin 0.05
    p, R = c.tcp_pose(q)
    c.compute(q, np.zeros(7), p, None, None, R)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_joint_state_is_a_joint_limit_error(bad: float) -> None:
    c = controller()
    p, R = c.tcp_pose(Q_HOME)
    q = Q_HOME.copy()
    q[2] = bad
    with pytest.raises(JointLimitError, match="not finite"):
        c.compute(q, np.zeros(7), p, None, None, R)
    dq = np.zeros(7)
    dq[0] = bad
    with pytest.raises(JointLimitError, match="not finite"):
        c.compute(Q_HOME, dq, p, None, None, R)


def test_non_finite_or_malformed_targets_are_rejected_naming_the_argument() -> None:
    c = controller()
    p, R = c.tcp_pose(Q_HOME)
    z = np.zeros(3)
    with pytest.raises(ValueError, match="p_des_m is not finite"):
        c.compute(Q_HOME, np.zeros(7), np.array([np.nan, 0.0, 0.3]), z, z, R)
    with pytest.raises(ValueError, match="v_des_mps is not finite"):
        c.compute(Q_HOME, np.zeros(7), p, np.array([0.0, np.inf, 0.0]), z, R)
    with pytest.raises(ValueError, match="a_des_mps2 is not finite"):
        c.compute(Q_HOME, np.zeros(7), p, z, np.array([0.0, 0.0, -np.inf]), R)
    R_nan = R.copy()
    R_nan[1, 1] = np.nan
    with pytest.raises(ValueError, match="R_des is not finite"):
        c.compute(Q_HOME, np.zeros(7), p, z, z, R_nan)
    with pytest.raises(ValueError, match="not a rotation"):
        c.compute(Q_HOME, np.zeros(7), p, z, z, 1.1 * R)
    with pytest.raises(ValueError, match="not a rotation"):
        c.compute(Q_HOME, np.zeros(7), p, z, z, -R)  # orthonormal but a reflection
    with pytest.raises(ValueError, match=r"p_des_m must have shape \(3,\)"):
        c.compute(Q_HOME, np.zeros(7), p[:2], z, z, R)


def test_compute_before_reset_says_to_reset() -> None:
    c = impedance_controller()
    with pytest.raises(RuntimeError, match=r"reset\(q\)"):
        c.compute(Q_HOME, np.zeros(7), np.zeros(3), None, None, np.eye(3))


# --- holding after an abort -----------------------------------------------------------------------------
def test_hold_keeps_the_pose_captured_after_start_hold_even_near_a_limit() -> None:
    c = controller(dt_s=0.001, joint_limit_stiffness_nm_per_rad=0.0)  # the hold alone; repulsion tested apart
    q = Q_HOME.copy()
    q[3] = c.model.upperPositionLimit[3] - 0.01  # inside the margin ...
    p, R = c.tcp_pose(q)
    towards = np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0])  # ... and still moving towards the limit: refused
    with pytest.raises(JointLimitError):
        c.compute(q, towards, p, None, None, R)
    c.start_hold()
    for _ in range(100):  # let the rate limit (1 N m per step) settle onto the holding torque
        tau = c.hold_torque(q, np.zeros(7))
    np.testing.assert_allclose(tau, c.gravity_torque(q), atol=1e-6)  # still: just hold against gravity
    moved = q + np.array([0.0, 0.0, 0.0, -0.02, 0.0, 0.0, 0.0])  # something pushed the elbow
    tau = c.hold_torque(moved, np.zeros(7))
    p_moved = c.tcp_pose(moved)[0]
    acc = tcp_acceleration(c, moved, np.zeros(7), tau)
    assert np.dot(acc[:3], p - p_moved) > 0.0  # pulled back towards the captured pose


# --- closed loop in the simulator -------------------------------------------------------------------------
SIM_DT_S = ARM_TIME_STEP_S


@pytest.fixture(scope="module")
def world() -> Iterator[ClothWorld]:
    with arm_world(4) as w:
        yield w


def follow(world: ClothWorld, c: CartesianImpedanceController, segment: Segment, R: np.ndarray,
           errors: list[float] | None = None) -> None:
    """Play `segment` through the controller; append PyBullet's TCP error [m] at each command to `errors`."""
    panda = world.panda
    assert panda is not None

    def before_step(i: int) -> None:
        state = panda.joint_state()
        p, v, a = segment.sample(i * SIM_DT_S)
        panda.apply_torques(c.compute(state.q_rad, state.dq_rad_s, p, v, a, R))
        if errors is not None:
            errors.append(float(np.linalg.norm(panda.tcp_pose()[0] - p)))

    world.step(round(segment.duration_s / SIM_DT_S), before_step)


def test_tracks_a_line_in_the_simulator_within_2_mm_rms(world: ClothWorld) -> None:
    world.reset(TOKEN_CLOTH)  # the cloth lies flat on the table, far below the path
    assert world.panda is not None
    c = impedance_controller(world.panda.joint_state().q_rad)
    home, R = c.tcp_pose(world.panda.joint_state().q_rad)
    np.testing.assert_allclose(home, world.panda.tcp_pose()[0], atol=1e-6)  # Pinocchio and PyBullet agree
    start, end = np.array([0.4, -0.15, 0.3]), np.array([0.4, 0.15, 0.3])
    follow(world, c, line_segment("approach", home, start, 1.5), R)
    follow(world, c, line_segment("settle", start, start, 0.3), R)
    errors: list[float] = []
    follow(world, c, line_segment("line", start, end, 2.0), R, errors)
    rms_mm = 1e3 * float(np.sqrt(np.mean(np.square(errors))))
    assert rms_mm <= 2.0, f"RMS tracking error {rms_mm:.2f} mm over the 0.3 m line, target 2 mm"
    assert np.linalg.norm(world.panda.tcp_pose()[0] - end) < 0.002


def step_response(world: ClothWorld, config: ImpedanceConfig, axis: int, step_m: float = 0.005,
                  duration_s: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    """(K,) TCP displacement along `axis` [m] after the target jumps by `step_m` at rest, and (K, 7) dq [rad/s]."""
    world.reset(TOKEN_CLOTH)
    panda = world.panda
    assert panda is not None
    c = impedance_controller(panda.joint_state().q_rad, config=config)
    p0, R = c.tcp_pose(panda.joint_state().q_rad)
    target = p0.copy()
    target[axis] += step_m
    moved, velocities = [], []

    def before_step(_i: int) -> None:
        state = panda.joint_state()
        panda.apply_torques(c.compute(state.q_rad, state.dq_rad_s, target, None, None, R))
        moved.append(panda.tcp_pose()[0][axis] - p0[axis])
        velocities.append(state.dq_rad_s)

    world.step(round(duration_s / SIM_DT_S), before_step)
    return np.array(moved), np.array(velocities)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_target_step_settles_without_overshoot_in_the_simulator(world: ClothWorld, axis: int) -> None:
    moved, _ = step_response(world, ImpedanceConfig(), axis)
    assert moved.max() < 0.005 * 1.02  # critically damped: no overshoot beyond 2 %
    assert abs(moved[-1] - 0.005) < 2e-4  # and it gets there within 0.6 s


def test_unit_mass_damping_is_not_critically_damped_on_the_arm(world: ClothWorld) -> None:
    # franka_ros2's D = 2 sqrt(K) assumes 1 kg; the Panda's TCP is heavier, so the same step overshoots.
    moved, _ = step_response(world, ImpedanceConfig(mass_scaled_damping=False), axis=2)
    assert moved.max() > 0.005 * 1.1


def test_holding_still_does_not_chatter_the_wrist(world: ClothWorld) -> None:
    # Regression: with D = 2 sqrt(K_rot) = 20 N m s/rad on joint 7 (0.007 kg m^2) the 1 kHz loop is unstable and
    # joint 7 oscillated at about 0.04 rad/s RMS, held only by the torque rate limit.
    _, velocities = step_response(world, ImpedanceConfig(), axis=2, step_m=0.0, duration_s=1.0)
    assert np.sqrt(np.mean(np.square(velocities[500:]), axis=0)).max() < 1e-3


def test_after_a_tracking_abort_the_hold_keeps_the_arm_still(world: ClothWorld) -> None:
    world.reset(TOKEN_CLOTH)
    panda = world.panda
    assert panda is not None
    c = impedance_controller(panda.joint_state().q_rad)
    home, R = c.tcp_pose(panda.joint_state().q_rad)
    direction = np.array([1.0, 0.0, -1.0]) / np.sqrt(2.0)
    speed_mps = 1.5  # from rest at once: the arm falls behind and compute() aborts

    def runaway(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return home + direction * speed_mps * t, direction * speed_mps, np.zeros(3)

    with pytest.raises(TrackingError):
        follow(world, c, Segment("runaway", 0.3, runaway), R)
    aborted_at = panda.tcp_pose()[0]
    state = panda.joint_state()
    jac = pin.computeFrameJacobian(c.model, c.model.createData(), state.q_rad, c.model.getFrameId("panda_hand_tcp"),
                                   pin.LOCAL_WORLD_ALIGNED)
    assert np.linalg.norm((jac @ state.dq_rad_s)[:3]) > 0.1  # m/s: the arm was moving when it aborted

    def hold(_i: int) -> None:
        state = panda.joint_state()
        panda.apply_torques(c.hold_torque(state.q_rad, state.dq_rad_s))

    c.start_hold()
    world.step(round(0.8 / SIM_DT_S), hold)  # it coasts on (about 70 mm), then comes back
    held_at = panda.tcp_pose()[0]
    assert np.linalg.norm(held_at - aborted_at) < 1e-3  # back where it aborted, not at the runaway target
    world.step(round(0.4 / SIM_DT_S), hold)
    assert np.linalg.norm(panda.tcp_pose()[0] - held_at) < 2e-4  # and still
