"""Cartesian impedance control of the Franka Panda's TCP (`panda_hand_tcp`), computed with Pinocchio.

The law, every control step (world-aligned quantities, the Jacobian J is LOCAL_WORLD_ALIGNED):

    e       = [p_des - p ; log3(R_des R^T)]                    (6,) position [m] and rotation-vector [rad] error
    F       = K e + D (v_des - J dq) + Lambda ([a_des ; 0] - dJ/dt dq)
                                                               (6,) wrench; Lambda = (J M^-1 J^T + eps I)^-1
    tau     = J^T F + (I - J^T Jbar^T) (K_n (q_n - q) - D_n dq) + C(q, dq) dq + g(q)

with D_i = 2 zeta sqrt(K_i Lambda_ii) (critically damped for the apparent mass; D = 2 zeta sqrt(K), the
unit-mass convention of franka_ros2, with `mass_scaled_damping = False`), D_n = 2 sqrt(K_n) and the
dynamically consistent inverse Jbar = M^-1 J^T Lambda, so the posture term cannot disturb the TCP.

With C dq + g compensated in joint space the TCP still accelerates as x'' = Lambda^-1 F + dJ/dt dq; the bias
term -Lambda dJ/dt dq (the TCP's centripetal and Coriolis accelerations) cancels the second part. On the
simulated Panda it cuts the RMS error of a pick-and-place transfer at K = 1500 N/m by more than an order of
magnitude (bench/tracking.py measures both; docs/benchmarks.md has the table); `bias_acceleration_compensation
= False` gives the plain law.

The orientation error comes from log3, whose angle lies in [0, pi]: the shortest rotation is always taken,
which is what the quaternion hemisphere flip of franka_ros2's example controller achieves.

Joint limits. Within `joint_limit_zone_rad` of a URDF limit a spring-damper pushes the joint back,

    tau_lim_i = K_l (z - d_i) - 2 sqrt(K_l I_i) (velocity towards the limit),   I_i = 1 / (M^-1)_ii,

added in joint space, not projected: near a limit the joint has priority over the TCP (the TCP then lags,
which the tracking check watches). Within `joint_limit_margin_rad` a step is refused (JointLimitError) only
when the joint would still move towards its limit after it, i.e. dq_i + dt (M^-1 (tau - C dq - g))_i points
at the limit: a joint may start inside the margin and be driven out of it. Beyond the limit itself, or with
a non-finite state, every step is refused. The command, repulsion included, is then saturated to the joint
torque limits and its change per step to `torque_rate_limit_nm_per_s * dt_s`.

`joint_torque()` is the joint-space counterpart (computed torque, tau = M (ddq_des + w^2 e + 2 w de) +
C dq + g) with the same repulsion, saturation and checks: what moves the arm out of a limit's zone.

Frames: `world` is the Panda's base frame (z up); rotation matrices are R_world_tcp (3, 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin

from qdp_common.fields import bounded, check_bounds

TCP_FRAME = "panda_hand_tcp"
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
FINGER_LOCK_M = 0.01
"""Where the fingers are locked in the reduced model [m]; the simulator holds them there too
(qdp_franka_sim.core.panda.FINGER_OPEN_M, checked by a test) and they barely shift the hand's mass."""
RATED_TORQUE_NM = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
"""The Panda's joint torque ratings [N m]; configured limits may be lower, never higher."""
_STILL_RAD_S = 1e-3
"""Inside the margin, a joint moving towards its limit more slowly than this counts as standing still [rad/s]
(at this speed it needs 50 s to cross a 0.05 rad margin): rounding and sensor noise do not abort the arm."""
_LAMBDA_REGULARISATION = 1e-6
"""eps added to J M^-1 J^T before inverting it: keeps Lambda finite at singularities while changing it by
about 1e-5 relative in the workspace (the smallest eigenvalue of J M^-1 J^T there is about 0.09)."""


class TrackingError(RuntimeError):
    """The TCP is too far from its target: the arm is blocked, overloaded or the target jumped."""


class JointLimitError(RuntimeError):
    """A joint is too close to (or beyond) its position limit, or the joint state is not finite."""


@dataclass(frozen=True)
class ImpedanceConfig:
    """Gains and safety limits of the Cartesian impedance controller."""

    translational_stiffness_n_per_m: float = bounded(1500.0, 10.0, 5000.0)
    """Stiffness K of the TCP position, the same along x, y and z [N/m]."""
    rotational_stiffness_nm_per_rad: float = bounded(100.0, 1.0, 300.0)
    """Stiffness of the TCP orientation, the same about x, y and z [N m/rad]."""
    damping_ratio: float = bounded(1.0, 0.1, 3.0)
    """zeta, for translation and rotation alike (1.0: critically damped) [-]. See `mass_scaled_damping`."""
    mass_scaled_damping: bool = True
    """True: D_i = 2 zeta sqrt(K_i Lambda_ii), critically damped for the TCP's actual apparent mass at each
    posture. False: D = 2 zeta sqrt(K), franka_ros2's unit-mass convention. With that one, the default
    rotational gains (D = 20 N m s/rad) about the flange axis, where the light wrist (joint 7: 0.007 kg m^2
    in the URDF, no rotor inertia in PyBullet) gives D dt / I = 3 > 2 at 1 kHz, make the discrete loop
    unstable: joint 7 chatters in a limit cycle held only by the torque rate limit."""
    nullspace_stiffness: float = bounded(10.0, 0.0, 100.0)
    """Stiffness K_n pulling the joints towards the posture captured by reset() [N m/rad]; damped with
    D_n = 2 sqrt(K_n) and projected into the nullspace of the TCP task."""
    acceleration_feedforward: bool = True
    """Add Lambda a_des, the wrench that accelerates the TCP's apparent mass as planned."""
    bias_acceleration_compensation: bool = True
    """Subtract Lambda dJ/dt dq, the wrench of the TCP acceleration that the joint velocities alone cause
    (centripetal, Coriolis); without it the TCP lags on curved or fast paths."""
    torque_limits_nm: tuple[float, float, float, float, float, float, float] = bounded(
        RATED_TORQUE_NM, 0.0, max(RATED_TORQUE_NM), rule=f"7 values, each above 0 and at most its joint's rating "
                                                          f"{list(RATED_TORQUE_NM)}")
    """Largest |torque| commanded to each of the 7 joints [N m], at most the Panda's rating."""
    torque_rate_limit_nm_per_s: float = bounded(1000.0, 1.0, 10000.0)
    """Largest change of a joint's commanded torque per second [N m/s] (1 N m per step at 1 kHz, as on
    the real Panda)."""
    max_tracking_error_m: float = bounded(0.05, 0.001, 0.5)
    """compute() raises TrackingError when the TCP is farther than this from its target [m]."""
    joint_limit_margin_rad: float = bounded(0.05, 0.0, 0.5)
    """Closer than this to its URDF limit, a joint that would still move towards the limit after the step
    makes compute() and joint_torque() raise JointLimitError [rad]."""
    joint_limit_zone_rad: float = bounded(0.15, 0.0, 0.5, rule="at least joint_limit_margin_rad")
    """Closer than this to its URDF limit, a spring-damper pushes the joint back; at least
    joint_limit_margin_rad [rad]. The executors move the arm home in joint space before a primitive that
    would start with a joint in this zone."""
    joint_limit_stiffness_nm_per_rad: float = bounded(300.0, 0.0, 2000.0)
    """K_l of that spring [N m/rad] (damped with 2 sqrt(K_l I_i)); 0 turns it off. The default gives 30 N m
    at the margin (a wrist joint saturates at its 12 N m) and keeps the elbow 0.15 rad from its limit while the
    TCP is lowered onto a place beyond reach at the workspace's far corner (0.10 rad with K_l = 0)."""
    joint_tracking_bandwidth_rad_s: float = bounded(10.0, 1.0, 50.0)
    """w of joint_torque()'s critically damped joint-space feedback (per unit of the mass matrix:
    stiffness w^2, damping 2 w) [rad/s]."""

    def __post_init__(self) -> None:
        check_bounds(self, "impedance.")
        for name in ("mass_scaled_damping", "acceleration_feedforward", "bias_acceleration_compensation"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"impedance.{name} = {getattr(self, name)!r} must be a bool (true or false)")
        limits = tuple(self.torque_limits_nm)
        if len(limits) != 7:
            raise ValueError(f"impedance.torque_limits_nm = {limits!r} must have 7 values, one per joint")
        for i, (value, rated) in enumerate(zip(limits, RATED_TORQUE_NM)):
            if not (math.isfinite(value) and 0.0 < value <= rated):
                raise ValueError(f"impedance.torque_limits_nm[{i}] = {value!r} must be in (0, {rated}] N m "
                                 f"(joint {i + 1}'s rating)")
        if self.joint_limit_zone_rad < self.joint_limit_margin_rad:
            raise ValueError(f"impedance.joint_limit_zone_rad = {self.joint_limit_zone_rad!r} must be at least "
                             f"joint_limit_margin_rad = {self.joint_limit_margin_rad!r}")

    @property
    def translational_damping_unit_mass_n_s_per_m(self) -> float:
        """2 zeta sqrt(K) [N s/m per sqrt(kg)]: D of the TCP position at unit apparent mass (the damping
        itself when mass_scaled_damping is False)."""
        return 2.0 * self.damping_ratio * math.sqrt(self.translational_stiffness_n_per_m)

    @property
    def rotational_damping_unit_mass_nm_s_per_rad(self) -> float:
        """2 zeta sqrt(K_rot) [N m s/rad per sqrt(kg m^2)]: D of the TCP orientation at unit apparent
        inertia (the damping itself when mass_scaled_damping is False)."""
        return 2.0 * self.damping_ratio * math.sqrt(self.rotational_stiffness_nm_per_rad)

    @property
    def nullspace_damping_nm_s_per_rad(self) -> float:
        """D_n = 2 sqrt(K_n) [N m s/rad]."""
        return 2.0 * math.sqrt(self.nullspace_stiffness)


@lru_cache(maxsize=1)
def panda_arm_model() -> pin.Model:
    """The Panda's 7-joint arm model (fingers locked at FINGER_LOCK_M), loaded once per process."""
    import example_robot_data

    full = example_robot_data.load("panda").model
    q_ref = pin.neutral(full)
    locked = [full.getJointId(name) for name in FINGER_JOINTS]
    for jid in locked:
        q_ref[full.joints[jid].idx_q] = FINGER_LOCK_M
    model = pin.buildReducedModel(full, locked, q_ref)
    names = tuple(model.names[i] for i in range(1, model.njoints))
    if names != ARM_JOINTS or model.nq != 7 or not model.existFrame(TCP_FRAME):
        raise RuntimeError(f"unexpected reduced Panda model: joints {names}, nq {model.nq}; "
                           f"expected {ARM_JOINTS} and a frame {TCP_FRAME!r}")
    return model


def _as_vector(name: str, value: np.ndarray | None, size: int) -> np.ndarray:
    if value is None:
        return np.zeros(size)
    v = np.asarray(value, dtype=float)
    if v.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {v.shape}")
    return v


class CartesianImpedanceController:
    """Joint torques that make the Panda's TCP behave like a spring-damper around a moving target.

    Use: `reset(q)` once at the start (captures the nullspace posture), then `compute(...)` every
    `dt_s`. After an abort (TrackingError, JointLimitError), `start_hold()` and `hold_torque(q, dq)`
    every step keep the arm where it is. Holding makes the held posture the nullspace posture; compute()
    may follow on directly (the torque stays continuous: the rate limit carries on from the last command).
    `joint_torque(...)` every step follows a joint-space reference instead (to leave a joint limit's zone).
    """

    def __init__(self, config: ImpedanceConfig | None = None, dt_s: float = 0.001) -> None:
        if not (math.isfinite(dt_s) and 1e-5 <= dt_s <= 0.1):
            raise ValueError(f"controller dt_s = {dt_s!r} must be in [1e-05, 0.1] s")
        self.config = config = ImpedanceConfig() if config is None else config
        self.dt_s = dt_s
        self.model = panda_arm_model()
        self._data = self.model.createData()
        self._tcp = self.model.getFrameId(TCP_FRAME)
        self._lower, self._upper = self.model.lowerPositionLimit.copy(), self.model.upperPositionLimit.copy()
        self._zone_low = self._lower + config.joint_limit_zone_rad
        self._zone_high = self._upper - config.joint_limit_zone_rad
        self._margin_low = self._lower + config.joint_limit_margin_rad
        self._margin_high = self._upper - config.joint_limit_margin_rad
        k_t, k_r = config.translational_stiffness_n_per_m, config.rotational_stiffness_nm_per_rad
        d_t, d_r = config.translational_damping_unit_mass_n_s_per_m, config.rotational_damping_unit_mass_nm_s_per_rad
        self._stiffness = np.array([k_t] * 3 + [k_r] * 3)
        self._damping = np.array([d_t] * 3 + [d_r] * 3)
        self._k_null = config.nullspace_stiffness
        self._d_null = config.nullspace_damping_nm_s_per_rad
        self._k_limit = config.joint_limit_stiffness_nm_per_rad
        self._w_joint = config.joint_tracking_bandwidth_rad_s
        self._tau_max = np.array(config.torque_limits_nm, dtype=float)
        self._dtau_max = config.torque_rate_limit_nm_per_s * dt_s
        self._eps_eye = _LAMBDA_REGULARISATION * np.eye(6)
        self._error = np.zeros(6)
        self._zero7 = np.zeros(7)
        self._v_des = np.zeros(6)
        self._q_null: np.ndarray | None = None
        self._tau_prev = np.zeros(7)
        self._hold: tuple[np.ndarray, np.ndarray] | None = None
        self._m_inv = np.eye(7)
        self._nle = np.zeros(7)
        self.last_position_error_m = 0.0
        """|p_des - p| at the latest compute() [m], for statistics."""

    # --- state ---------------------------------------------------------------------------------------
    def reset(self, q_rad: np.ndarray) -> None:
        """Start afresh at joint posture `q_rad` (7,) [rad]: it becomes the nullspace posture, the
        previous command becomes the gravity torque there (so the rate limit starts from holding still)."""
        q = self._checked_state(q_rad, np.zeros(7))[0]
        self._q_null = q.copy()
        self._tau_prev = pin.computeGeneralizedGravity(self.model, self._data, q).copy()
        self._hold = None
        self.last_position_error_m = 0.0

    def set_posture(self, q_rad: np.ndarray) -> None:
        """Make `q_rad` (7,) [rad] the nullspace posture of the following compute() calls (after
        joint_torque() has brought the arm there)."""
        self._q_null = self._checked_state(q_rad, np.zeros(7))[0].copy()

    def tcp_pose(self, q_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(3,) TCP position [m] and (3, 3) rotation R_world_tcp at joint posture `q_rad` (7,)."""
        q = self._checked_state(q_rad, np.zeros(7))[0]
        pin.framesForwardKinematics(self.model, self._data, q)
        placement = self._data.oMf[self._tcp]
        return placement.translation.copy(), placement.rotation.copy()

    def task_inertia(self, q_rad: np.ndarray) -> np.ndarray:
        """(6, 6) the TCP's operational-space inertia Lambda(q) = (J M^-1 J^T + eps I)^-1 at `q_rad` (7,), as the law
        computes it."""
        q = np.asarray(q_rad, dtype=float)
        jac = pin.computeFrameJacobian(self.model, self._data, q, self._tcp, pin.LOCAL_WORLD_ALIGNED)
        return np.linalg.inv(jac @ pin.computeMinverse(self.model, self._data, q) @ jac.T + self._eps_eye)

    def gravity_torque(self, q_rad: np.ndarray) -> np.ndarray:
        """(7,) joint torques [N m] that hold the arm against gravity at `q_rad`."""
        q = self._checked_state(q_rad, np.zeros(7))[0]
        return pin.computeGeneralizedGravity(self.model, self._data, q).copy()

    def joints_in_limit_zone(self, q_rad: np.ndarray) -> list[int]:
        """Indices (0-based) of the joints of `q_rad` (7,) closer than `joint_limit_zone_rad` to a limit."""
        q = self._checked_state(q_rad, np.zeros(7))[0]
        return np.flatnonzero((q < self._zone_low) | (q > self._zone_high)).tolist()

    def check_clear_of_margin(self, q_rad: np.ndarray) -> None:
        """Raise JointLimitError (naming the joint) if a joint of `q_rad` (7,) is within the margin."""
        q = self._checked_state(q_rad, np.zeros(7))[0]
        inside = np.flatnonzero((q < self._margin_low) | (q > self._margin_high))
        if inside.size:
            raise JointLimitError(self._limit_message(q, int(inside[0]), "after the move out of the margin"))

    # --- control -------------------------------------------------------------------------------------
    def compute(self, q_rad: np.ndarray, dq_rad_s: np.ndarray, p_des_m: np.ndarray,
                v_des_mps: np.ndarray | None, a_des_mps2: np.ndarray | None, R_des: np.ndarray) -> np.ndarray:
        """(7,) joint torques [N m] for joint state (7,) q [rad], dq [rad/s] and the TCP target: (3,)
        position [m], velocity [m/s] and acceleration [m/s^2] (None: zero), (3, 3) rotation R_world_tcp.

        Raises ValueError for a malformed or non-finite target; JointLimitError for a joint beyond its limit,
        a joint within `joint_limit_margin_rad` of it that this command would not stop moving towards it,
        or a non-finite state; TrackingError when the TCP is more than `max_tracking_error_m` from the target.
        """
        if self._q_null is None:
            raise RuntimeError("call reset(q) before compute(): the controller has no nullspace posture yet")
        q, dq = self._checked_state(q_rad, dq_rad_s, check_limits=True)
        p_des, v_des, a_des, R = self._checked_target(p_des_m, v_des_mps, a_des_mps2, R_des)
        tau = self._limited(self._law(q, dq, p_des, v_des, a_des, R, check_tracking=True))
        self._check_direction(q, dq, tau)
        return self._commit(tau)

    def joint_torque(self, q_rad: np.ndarray, dq_rad_s: np.ndarray, q_des_rad: np.ndarray,
                     dq_des_rad_s: np.ndarray, ddq_des_rad_s2: np.ndarray) -> np.ndarray:
        """(7,) joint torques [N m] that make joint state (7,) q [rad], dq [rad/s] follow the joint-space
        reference (7,) q_des [rad], dq_des [rad/s], ddq_des [rad/s^2]: M (ddq_des + w^2 (q_des - q) +
        2 w (dq_des - dq)) + C dq + g, plus the limit repulsion, saturated like compute(). Raises
        JointLimitError like compute(); the reference itself is not checked against the limits."""
        q, dq = self._checked_state(q_rad, dq_rad_s, check_limits=True)
        reference = [_as_vector(name, value, 7) for name, value in
                     (("q_des_rad", q_des_rad), ("dq_des_rad_s", dq_des_rad_s), ("ddq_des_rad_s2", ddq_des_rad_s2))]
        if not all(math.isfinite(float(r @ r)) for r in reference):
            raise ValueError(f"joint-space reference is not finite: {[r.tolist() for r in reference]}")
        q_des, dq_des, ddq_des = reference
        w = self._w_joint
        ddq_ref = ddq_des + w * w * (q_des - q) + 2.0 * w * (dq_des - dq)
        tau = pin.rnea(self.model, self._data, q, dq, ddq_ref).copy()
        self._m_inv = pin.computeMinverse(self.model, self._data, q)
        self._nle = pin.nonLinearEffects(self.model, self._data, q, dq)
        self._add_repulsion(tau, q, dq)
        tau = self._limited(tau)
        self._check_direction(q, dq, tau)
        return self._commit(tau)

    def start_hold(self) -> None:
        """Make the next hold_torque() capture the arm's pose as the one to hold (e.g. after an abort)."""
        self._hold = None

    def hold_torque(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray:
        """(7,) torques [N m] that hold the TCP (and the posture) still where they were at the first call
        after start_hold(). Never raises TrackingError or JointLimitError for a limit: it is what runs
        after those aborts (the limit repulsion still acts). Only a non-finite joint state is an error."""
        q, dq = self._checked_state(q_rad, dq_rad_s)
        if self._hold is None or self._q_null is None:
            self._hold = self.tcp_pose(q)
            self._q_null = q.copy()
        p, R = self._hold
        return self._commit(self._limited(self._law(q, dq, p, None, None, R, check_tracking=False)))

    # --- internals -----------------------------------------------------------------------------------
    def _law(self, q: np.ndarray, dq: np.ndarray, p_des: np.ndarray, v_des: np.ndarray | None,
             a_des: np.ndarray | None, R_des: np.ndarray, check_tracking: bool) -> np.ndarray:
        model, data = self.model, self._data
        nle = self._nle = pin.nonLinearEffects(model, data, q, dq)  # C(q, dq) dq + g(q)
        m_inv = self._m_inv = pin.computeMinverse(model, data, q)
        jac = pin.computeFrameJacobian(model, data, q, self._tcp, pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(model, data, self._tcp)
        placement = data.oMf[self._tcp]
        err = self._error
        np.subtract(p_des, placement.translation, out=err[:3])
        dist = math.sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2])
        self.last_position_error_m = dist
        if check_tracking and dist > self.config.max_tracking_error_m:
            raise TrackingError(
                f"TCP is {dist * 1e3:.1f} mm from its target, beyond max_tracking_error_m = "
                f"{self.config.max_tracking_error_m * 1e3:.1f} mm: the arm is blocked or overloaded, or the target "
                "jumped. Abort the motion and hold the arm (start_hold(), then hold_torque() every step); "
                "plan a slower or reachable path"
            )
        err[3:] = pin.log3(R_des @ placement.rotation.T)
        if v_des is not None:
            self._v_des[:3] = v_des
        else:
            self._v_des[:3] = 0.0
        m_inv_jt = m_inv @ jac.T
        lam = np.linalg.inv(jac @ m_inv_jt + self._eps_eye)
        damping = self._damping * np.sqrt(lam.diagonal()) if self.config.mass_scaled_damping else self._damping
        wrench = self._stiffness * err + damping * (self._v_des - jac @ dq)
        if a_des is not None and self.config.acceleration_feedforward:
            wrench += lam[:, :3] @ a_des
        if self.config.bias_acceleration_compensation:
            pin.forwardKinematics(model, data, q, dq, self._zero7)  # with ddq = 0 the TCP acceleration is dJ/dt dq
            bias = pin.getFrameClassicalAcceleration(model, data, self._tcp, pin.LOCAL_WORLD_ALIGNED).vector
            wrench -= lam @ bias
        posture = self._k_null * (self._q_null - q) - self._d_null * dq
        # (I - J^T Jbar^T) y with Jbar^T = Lambda J M^-1, and J M^-1 = (M^-1 J^T)^T since M^-1 is symmetric.
        posture -= jac.T @ (lam @ (m_inv_jt.T @ posture))
        tau = jac.T @ wrench
        tau += posture
        tau += nle
        self._add_repulsion(tau, q, dq)
        return tau

    def _add_repulsion(self, tau: np.ndarray, q: np.ndarray, dq: np.ndarray) -> None:
        """tau += K_l (z - d) - 2 sqrt(K_l I) (velocity towards the limit) for the joints in a limit's zone."""
        below, above = q < self._zone_low, q > self._zone_high
        if self._k_limit == 0.0 or not (below.any() or above.any()):
            return
        # Pushes up from the lower limit (> 0), down from the upper one (< 0); the damper only brakes.
        spring = np.where(below, self._zone_low - q, 0.0) + np.where(above, self._zone_high - q, 0.0)
        towards = np.where(below, np.minimum(dq, 0.0), 0.0) + np.where(above, np.maximum(dq, 0.0), 0.0)
        damping = 2.0 * np.sqrt(self._k_limit / self._m_inv.diagonal())
        tau += self._k_limit * spring - damping * towards

    def _limited(self, tau: np.ndarray) -> np.ndarray:
        np.clip(tau, -self._tau_max, self._tau_max, out=tau)
        prev = self._tau_prev
        np.clip(tau, prev - self._dtau_max, prev + self._dtau_max, out=tau)
        return tau

    def _commit(self, tau: np.ndarray) -> np.ndarray:
        """The rate limit carries on from `tau`: call it once the command is going out."""
        self._tau_prev[:] = tau
        return tau

    def _check_direction(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> None:
        """JointLimitError if a joint inside the margin would still move towards its limit after `tau`."""
        below, above = q < self._margin_low, q > self._margin_high
        if not (below.any() or above.any()):
            return
        dq_next = dq + self.dt_s * (self._m_inv @ (tau - self._nle))  # contact forces unknown: left out
        towards = np.where(below, -dq_next, 0.0) + np.where(above, dq_next, 0.0)
        i = int(np.argmax(towards))
        if towards[i] > _STILL_RAD_S:
            raise JointLimitError(self._limit_message(
                q, i, f"and the command would still move it towards the limit at {towards[i]:.3f} rad/s"))

    def _limit_message(self, q: np.ndarray, i: int, why: str) -> str:
        low, high = self._lower[i], self._upper[i]
        return (f"joint {i + 1} is at {q[i]:.4f} rad, within joint_limit_margin_rad = "
                f"{self.config.joint_limit_margin_rad} rad of its limits [{low:.4f}, {high:.4f}] rad (or beyond), "
                f"{why}. Abort the motion and hold the arm (start_hold(), then hold_torque()); move it out of the "
                "margin in joint space (joint_torque(), as the executors do before the next primitive) and choose "
                "targets that keep the joints away from their limits")

    def _checked_state(self, q_rad: np.ndarray, dq_rad_s: np.ndarray,
                       check_limits: bool = False) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(q_rad, dtype=float)
        dq = np.asarray(dq_rad_s, dtype=float)
        if q.shape != (7,) or dq.shape != (7,):
            raise ValueError(f"joint state must be 7 arm joints, got q {q.shape} and dq {dq.shape}")
        # One dot product per vector is the cheapest finiteness test: NaN or inf anywhere makes it non-finite.
        if not (math.isfinite(q @ q) and math.isfinite(dq @ dq)):
            raise JointLimitError(f"joint state is not finite (q = {q}, dq = {dq}): the sensor data or the "
                                  "simulation broke; stop the motion and reset the robot")
        if check_limits and ((q < self._lower).any() or (q > self._upper).any()):
            i = int(np.argmax(np.maximum(self._lower - q, q - self._upper)))
            raise JointLimitError(self._limit_message(q, i, "beyond the limit itself"))
        return q, dq

    @staticmethod
    def _checked_target(p_des_m: np.ndarray, v_des_mps: np.ndarray | None, a_des_mps2: np.ndarray | None,
                        R_des: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray]:
        p = _as_vector("p_des_m", p_des_m, 3)
        v = None if v_des_mps is None else _as_vector("v_des_mps", v_des_mps, 3)
        a = None if a_des_mps2 is None else _as_vector("a_des_mps2", a_des_mps2, 3)
        R = np.asarray(R_des, dtype=float)
        if R.shape != (3, 3):
            raise ValueError(f"R_des must have shape (3, 3), got {R.shape}")
        for name, value in (("p_des_m", p), ("v_des_mps", v), ("a_des_mps2", a), ("R_des", R)):
            if value is not None and not math.isfinite(float(value.sum())):
                raise ValueError(f"target {name} is not finite: {value.tolist()}; the trajectory is broken")
        if not _is_rotation(R):
            raise ValueError(f"R_des is not a rotation matrix (orthonormal, determinant +1): {R.tolist()}")
        return p, v, a, R


def _is_rotation(R: np.ndarray, tol: float = 1e-6) -> bool:
    # Scalar arithmetic on a list: about 1 us, several times cheaper than numpy on a 3 x 3.
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    off = (abs(a * a + b * b + c * c - 1.0) + abs(d * d + e * e + f * f - 1.0) + abs(g * g + h * h + i * i - 1.0)
           + abs(a * d + b * e + c * f) + abs(a * g + b * h + c * i) + abs(d * g + e * h + f * i))
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return off < tol and det > 0.0
