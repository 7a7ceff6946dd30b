"""External mode: the TCP pose reference that primitives_node streams to the robot's own Cartesian controller.

On a real Franka the 1 kHz impedance law runs in a C++ controller (franka_ros2's
`cartesian_impedance_example_controller`, CRISP's) that follows a `geometry_msgs/PoseStamped` target in the
robot's base frame (`<prefix>_link0`). With `controller: external`, primitives_node plans and validates as in
internal mode and runs the same `PrimitiveRun`, but with a `ReferenceLaw` in place of the impedance controller:
once per stream period (`reference.rate_hz`) it takes the robot's measured joint state and returns the next
`PoseTarget` instead of torques.

Feed-forward. A pose-only reference has no velocity or acceleration: the controller's damping D pulls against
the motion and the TCP's apparent mass Lambda against its acceleration, so a spring-damper lags by about
(D v + Lambda a) / K. The target leads the plan by exactly that, p_ref = p(t) + K^-1 (D(q) v(t) + Lambda(q) a(t)),
with the robot controller's translational stiffness K and damping law (`reference.stiffness_n_per_m`,
`damping_ratio`, `mass_scaled_damping`: the user's to match to the real controller's) and Lambda from Pinocchio at
the measured posture. `lead: false` streams the plan itself (bench/reference_tracking.py shows what the lead buys).

Monitoring. The tracking error is |p(t) - p_measured| (the plan, not the led target, against the TCP from the joint
state by Pinocchio's forward kinematics); beyond `impedance.max_tracking_error_m` it raises TrackingError and the run
aborts and holds exactly as in internal mode (the hold streams the TCP pose measured at the abort). A joint within
`impedance.joint_limit_margin_rad` of a limit and still moving towards it raises JointLimitError.

`HeldTargetController` is the robot's side in the sim: qdp's impedance law at 1 kHz on the latest target, holding it
when the stream stops, its effort without gravity (`effort`) and the joint torque the robot applies with its own
gravity compensation added (`robot_torque`), as a Franka does.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin

from qdp_common.fields import bounded, check_bounds, ruled
from qdp_primitives.core.impedance import CartesianImpedanceController, ImpedanceConfig, JointLimitError, TrackingError

Controller = Literal["internal", "external"]
CONTROLLERS: tuple[str, ...] = ("internal", "external")
"""primitives_node's `controller`: `internal` (its own Pinocchio law, torques at 1 kHz in lockstep) or `external`
(a Cartesian pose reference streamed to the robot's controller)."""
EQUILIBRIUM_POSE_TOPIC = "/cartesian_impedance_example_controller/equilibrium_pose"
"""franka_ros2's example controller's `~/equilibrium_pose` (geometry_msgs/PoseStamped), under its node name."""
STANDIN_NODE = "cartesian_impedance_example_controller"
"""The sim's stand-in of that controller takes its name, so `~/equilibrium_pose` resolves to the same topic."""
STANDIN_MAX_TRACKING_ERROR_M = 0.5
"""The stand-in never aborts on a tracking error (a real controller has no such check): it pulls towards the
target however far it is, within the torque and rate limits; primitives_node's monitoring watches the error."""


def base_frame(prefix: str) -> str:
    """The robot's base frame for its joint prefix (`panda_link0`, `fr3_link0`): the frame of the targets."""
    return f"{prefix}_link0"


@dataclass(frozen=True)
class ReferenceConfig:
    """How primitives_node streams the reference in external mode (its `reference.*` parameters)."""

    topic: str = ruled(EQUILIBRIUM_POSE_TOPIC, "a non-empty topic name")
    """Topic of the robot controller's pose target (geometry_msgs/PoseStamped, base frame)."""
    state_topic: str = ruled("joint_states", "a non-empty topic name")
    """The robot's joint states (by name, with `robot.joint_prefix`); the stream is paced by their stamps, so the
    rate is at most theirs (the sim's every `node.joint_state_period_s`, franka_ros2's `franka/joint_states` 1 kHz)."""
    rate_hz: float = bounded(100.0, 1.0, 1000.0)
    """Targets per second of robot time [Hz]: one per joint state at most, one per 1 / rate_hz."""
    stiffness_n_per_m: float = bounded(1500.0, 10.0, 5000.0)
    """The robot controller's translational stiffness K [N/m]."""
    damping_ratio: float = bounded(1.0, 0.0, 3.0)
    """The robot controller's damping ratio zeta [-]."""
    mass_scaled_damping: bool = True
    """True: the controller's D_i = 2 zeta sqrt(K Lambda_ii) (qdp's law, the sim's stand-in; 160-260 N s/m around
    the ready pose); False: D = 2 zeta sqrt(K), franka_ros2's example controller."""
    lead: bool = True
    """Lead the plan by the controller's lag (K^-1 (D v + Lambda a)); false: stream the plan itself."""
    max_gap_s: float = bounded(0.5, 0.005, 5.0)
    """Longest robot time between two targets before the goal fails as a stalled stream [s]. A shorter stall is a
    pause: the controller holds the last target and the stream goes on from there."""

    def __post_init__(self) -> None:
        check_bounds(self, "reference.")
        for name in ("topic", "state_topic"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip() or " " in value:
                raise ValueError(f"reference.{name} = {value!r} must be a non-empty topic name without spaces")

    @property
    def period_s(self) -> float:
        """Robot time between two targets [s]."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class PoseTarget:
    """One reference for the robot's Cartesian controller: the TCP pose in the base frame."""

    position_m: np.ndarray
    """(3,) TCP position [m]."""
    R_base_tcp: np.ndarray
    """(3, 3) TCP orientation."""

    @property
    def quaternion_xyzw(self) -> np.ndarray:
        """(4,) the orientation as a unit quaternion, x y z w, w >= 0."""
        quat = pin.Quaternion(self.R_base_tcp).coeffs().copy()  # pinocchio's coeffs() are x y z w
        return -quat if quat[3] < 0 else quat

    @staticmethod
    def from_pose(position_m: np.ndarray, quaternion_xyzw: np.ndarray, frame_id: str, prefix: str) -> PoseTarget:
        """The target of a PoseStamped's fields; ValueError naming what is wrong (a frame other than the base
        frame, a non-finite value, a quaternion far from unit length)."""
        expected = base_frame(prefix)
        if frame_id != expected:
            raise ValueError(f"pose target in frame {frame_id!r}: expected the robot's base frame {expected!r}")
        p, quat = np.asarray(position_m, dtype=float), np.asarray(quaternion_xyzw, dtype=float)
        if p.shape != (3,) or quat.shape != (4,) or not np.isfinite(p).all() or not np.isfinite(quat).all():
            raise ValueError(f"pose target must be a finite position (3,) and quaternion (4,): {p}, {quat}")
        norm = float(np.linalg.norm(quat))
        if abs(norm - 1.0) > 1e-3:
            raise ValueError(f"pose target quaternion {quat.tolist()} has norm {norm:.4f}: expected a unit quaternion")
        x, y, z, w = quat / norm
        return PoseTarget(p, pin.Quaternion(w, x, y, z).toRotationMatrix())


class ReferenceLaw:
    """What PrimitiveRun calls in place of CartesianImpedanceController in external mode, under that class's method
    names (`compute`, `joint_torque`, `hold_torque`, ...), each returning the next PoseTarget instead of torques
    (see the module docstring). Kinematics and limit checks are the impedance controller's."""

    def __init__(self, config: ReferenceConfig, impedance: ImpedanceConfig | None = None) -> None:
        self.config = config
        self.kinematics = CartesianImpedanceController(impedance, config.period_s)
        self.impedance = self.kinematics.config
        self.dt_s = config.period_s
        self._hold: PoseTarget | None = None
        self.last_position_error_m = 0.0
        """|p_plan - p_measured| at the latest call [m], for statistics."""

    def reset(self, q_rad: np.ndarray) -> None:
        """Start afresh at `q_rad` (7,) [rad]."""
        self.kinematics.reset(q_rad)
        self._hold = None
        self.last_position_error_m = 0.0

    def set_posture(self, q_rad: np.ndarray) -> None:
        """The nullspace posture is the robot controller's own: only checked here."""
        self.kinematics.set_posture(q_rad)

    def tcp_pose(self, q_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(3,) TCP position [m] and (3, 3) rotation at `q_rad` (7,)."""
        return self.kinematics.tcp_pose(q_rad)

    def joints_in_limit_zone(self, q_rad: np.ndarray) -> list[int]:
        """Indices of the joints of `q_rad` closer than `joint_limit_zone_rad` to a limit."""
        return self.kinematics.joints_in_limit_zone(q_rad)

    def check_clear_of_margin(self, q_rad: np.ndarray) -> None:
        """JointLimitError if a joint of `q_rad` is within the limit margin."""
        self.kinematics.check_clear_of_margin(q_rad)

    def compute(self, q_rad: np.ndarray, dq_rad_s: np.ndarray, p_des_m: np.ndarray, v_des_mps: np.ndarray | None,
                a_des_mps2: np.ndarray | None, R_des: np.ndarray) -> PoseTarget:
        """The target for plan point p_des, v_des, R_des from measured joint state q, dq (a_des: the controller
        has no input for it); TrackingError / JointLimitError as the module docstring says."""
        p = np.asarray(p_des_m, dtype=float)
        self._monitor(q_rad, dq_rad_s, p)
        return PoseTarget(p + self.lead_m(q_rad, v_des_mps, a_des_mps2), np.asarray(R_des, dtype=float))

    def lead_m(self, q_rad: np.ndarray, v_mps: np.ndarray | None, a_mps2: np.ndarray | None) -> np.ndarray:
        """(3,) how far ahead of the plan point the target goes [m]: K^-1 (D(q) v + Lambda(q) a) at posture q."""
        cfg = self.config
        if not cfg.lead:
            return np.zeros(3)
        v = np.zeros(3) if v_mps is None else np.asarray(v_mps, dtype=float)
        a = np.zeros(3) if a_mps2 is None else np.asarray(a_mps2, dtype=float)
        # The translational block of the 6 x 6 Lambda, as the law's damping and acceleration terms use it.
        lam = self.kinematics.task_inertia(q_rad)[:3, :3]
        unit = 2.0 * cfg.damping_ratio * np.sqrt(cfg.stiffness_n_per_m)
        damping = unit * np.sqrt(lam.diagonal()) if cfg.mass_scaled_damping else np.full(3, unit)
        return (damping * v + lam @ a) / cfg.stiffness_n_per_m

    def joint_torque(self, q_rad: np.ndarray, dq_rad_s: np.ndarray, q_des_rad: np.ndarray, dq_des_rad_s: np.ndarray,
                     ddq_des_rad_s2: np.ndarray) -> PoseTarget:
        """A joint-space move as a Cartesian target: the TCP pose of q_des, led by its TCP velocity J(q_des) dq_des."""
        k = self.kinematics
        q_des, dq_des = np.asarray(q_des_rad, dtype=float), np.asarray(dq_des_rad_s, dtype=float)
        pin.forwardKinematics(k.model, k._data, q_des, dq_des, np.asarray(ddq_des_rad_s2, dtype=float))
        pin.updateFramePlacements(k.model, k._data)
        placement = k._data.oMf[k._tcp]
        p_des, R_des = placement.translation.copy(), placement.rotation.copy()
        v = pin.getFrameVelocity(k.model, k._data, k._tcp, pin.LOCAL_WORLD_ALIGNED).linear.copy()
        a = pin.getFrameClassicalAcceleration(k.model, k._data, k._tcp, pin.LOCAL_WORLD_ALIGNED).linear.copy()
        self._monitor(q_rad, dq_rad_s, p_des)
        return PoseTarget(p_des + self.lead_m(q_rad, v, a), R_des)

    def start_hold(self) -> None:
        """The next hold_torque() captures the TCP pose to hold."""
        self._hold = None

    def hold_torque(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> PoseTarget:
        """The TCP pose measured at the first call after start_hold(), unled: the arm holds still there."""
        if self._hold is None:
            self._hold = PoseTarget(*self.kinematics.tcp_pose(q_rad))
        return self._hold

    def _monitor(self, q_rad: np.ndarray, dq_rad_s: np.ndarray, p_plan: np.ndarray) -> None:
        q, dq = np.asarray(q_rad, dtype=float), np.asarray(dq_rad_s, dtype=float)
        if not (np.isfinite(q).all() and np.isfinite(dq).all()):
            raise JointLimitError(f"joint state is not finite (q = {q}, dq = {dq}): stop the motion")
        k, margin = self.kinematics, self.impedance.joint_limit_margin_rad
        towards = np.where(q < k._lower + margin, -dq, 0.0) + np.where(q > k._upper - margin, dq, 0.0)
        if towards.max() > 1e-3:
            i = int(np.argmax(towards))
            raise JointLimitError(k._limit_message(q, i, f"and it still moves towards the limit at {towards[i]:.3f} "
                                                         "rad/s"))
        error = float(np.linalg.norm(p_plan - k.tcp_pose(q)[0]))
        self.last_position_error_m = error
        if error > self.impedance.max_tracking_error_m:
            raise TrackingError(
                f"TCP is {error * 1e3:.1f} mm from the plan, beyond max_tracking_error_m = "
                f"{self.impedance.max_tracking_error_m * 1e3:.1f} mm (measured from the robot's joint states): the "
                "arm is blocked or overloaded, or the robot's controller does not follow the stream")


class HeldTargetController:
    """The robot's Cartesian impedance controller in the sim: CartesianImpedanceController's law every `dt_s` on the
    latest PoseTarget (pose only: no velocity, no acceleration), holding the TCP where it is until the first
    target and holding the last one when the stream stops. It never aborts: after a joint-limit refusal it holds
    (the law's hold, which keeps the limit repulsion)."""

    def __init__(self, impedance: ImpedanceConfig | None = None, dt_s: float = 0.001) -> None:
        config = impedance or ImpedanceConfig()
        config = dataclasses.replace(config, max_tracking_error_m=STANDIN_MAX_TRACKING_ERROR_M)
        self.law = CartesianImpedanceController(config, dt_s)
        self.target: PoseTarget | None = None
        self.targets = 0
        """Targets taken so far."""
        self.refusals = 0
        """Steps the law refused (a joint at its limit margin); the arm was held instead."""
        self._started = False

    def reset(self) -> None:
        """The arm was put somewhere else (a new episode in the sim): hold it where the next state finds it."""
        self.target, self._started = None, False

    def set_target(self, target: PoseTarget) -> None:
        """Follow `target` from the next step on."""
        self.target = target
        self.targets += 1

    def effort(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray:
        """(7,) the controller's commanded effort [N m]: the impedance law without the gravity torque."""
        if not self._started:
            self.law.reset(q_rad)
            self._started = True
        if self.target is None:
            self.target = PoseTarget(*self.law.tcp_pose(q_rad))
        try:
            tau = self.law.compute(q_rad, dq_rad_s, self.target.position_m, None, None, self.target.R_base_tcp)
        except (TrackingError, JointLimitError):
            self.refusals += 1
            self.law.start_hold()
            tau = self.law.hold_torque(q_rad, dq_rad_s)
        return tau - self.law.gravity_torque(q_rad)

    def robot_torque(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray:
        """(7,) what the joints get [N m]: the effort plus the robot's own gravity compensation."""
        return self.effort(q_rad, dq_rad_s) + self.law.gravity_torque(q_rad)
