"""The Franka Panda in PyBullet, from the same example-robot-data URDF that Pinocchio loads.

PyBullet's default link and joint damping is removed (so its inverse dynamics match Pinocchio's), the
seven arm joints are put in torque control (motors disabled first), and the two finger joints are held by
position control, standing in for the Franka Hand. The joint names, the ready posture (HOME_Q) and the finger
opening are qdp_common.core.robot's, shared with the nodes that run without a simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pybullet as pb

from qdp_common.core.robot import ARM_JOINTS, FINGER_JOINTS, FINGER_OPEN_M, HOME_Q

TCP_LINK = "panda_hand_tcp"
HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_hand_tcp")
"""Links that do not collide with the cloth: the grasp itself is modelled by an anchor at the TCP."""
BRAKE_TORQUE_NM = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
"""Largest torque the brakes (position motors) may use to hold each arm joint [N m]: the joint ratings."""


@lru_cache(maxsize=1)
def panda_urdf_path() -> str:
    """Path of example-robot-data's panda.urdf (the model Pinocchio loads too)."""
    import example_robot_data

    return str(example_robot_data.load_full("panda")[2])


@dataclass(frozen=True)
class JointState:
    """(7,) arm joint positions [rad] and velocities [rad/s]."""

    q_rad: np.ndarray
    dq_rad_s: np.ndarray


class PandaBody:
    """A Panda multibody in a PyBullet client, fixed at the world origin."""

    def __init__(self, client: int, q_rad: tuple[float, ...] = HOME_Q) -> None:
        self.client = client
        self.body = pb.loadURDF(panda_urdf_path(), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True,
                                flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        names = {}
        for j in range(pb.getNumJoints(self.body, physicsClientId=client)):
            info = pb.getJointInfo(self.body, j, physicsClientId=client)
            names[info[1].decode()] = j
            names[info[12].decode()] = j  # child link name -> its joint index = link index
        self.arm_joints = [names[n] for n in ARM_JOINTS]
        self.finger_joints = [names[n] for n in FINGER_JOINTS]
        self.tcp_link = names[TCP_LINK]
        self.hand_links = [names[n] for n in HAND_LINKS]
        self.movable_joints = self.arm_joints + self.finger_joints
        self.braked = False
        for link in range(-1, pb.getNumJoints(self.body, physicsClientId=client)):
            pb.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                              physicsClientId=client)
        self.reset(q_rad)
        # Torque control: disable the default velocity motors once, then command torques every step.
        pb.setJointMotorControlArray(self.body, self.arm_joints, pb.VELOCITY_CONTROL, forces=[0.0] * 7,
                                     physicsClientId=client)
        pb.setJointMotorControlArray(self.body, self.finger_joints, pb.POSITION_CONTROL,
                                     targetPositions=[FINGER_OPEN_M] * 2, forces=[70.0] * 2, physicsClientId=client)

    def reset(self, q_rad: tuple[float, ...] | np.ndarray) -> None:
        """Teleport the arm to `q_rad` (7,) at rest; fingers at FINGER_OPEN_M."""
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(f"arm posture must be 7 finite joint angles [rad], got {q!r}")
        for j, value in zip(self.arm_joints, q):
            pb.resetJointState(self.body, j, float(value), 0.0, physicsClientId=self.client)
        for j in self.finger_joints:
            pb.resetJointState(self.body, j, FINGER_OPEN_M, 0.0, physicsClientId=self.client)

    def joint_state(self) -> JointState:
        """Current arm joint positions and velocities."""
        states = pb.getJointStates(self.body, self.arm_joints, physicsClientId=self.client)
        return JointState(np.array([s[0] for s in states]), np.array([s[1] for s in states]))

    def brake(self) -> None:
        """Hold the arm at its current posture with position motors, as the Franka's brakes do when no
        controller commands it; the next `apply_torques` releases them."""
        q = self.joint_state().q_rad
        pb.setJointMotorControlArray(self.body, self.arm_joints, pb.POSITION_CONTROL, targetPositions=q.tolist(),
                                     targetVelocities=[0.0] * 7, forces=list(BRAKE_TORQUE_NM),
                                     physicsClientId=self.client)
        self.braked = True

    def apply_torques(self, tau_nm: np.ndarray) -> None:
        """Command (7,) arm joint torques [N m] for the next physics step (releasing the brakes if set)."""
        tau = np.asarray(tau_nm, dtype=float)
        if tau.shape != (7,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"torque command must be 7 finite values [N m], got {tau!r}")
        if self.braked:
            pb.setJointMotorControlArray(self.body, self.arm_joints, pb.VELOCITY_CONTROL, forces=[0.0] * 7,
                                         physicsClientId=self.client)
            self.braked = False
        pb.setJointMotorControlArray(self.body, self.arm_joints, pb.TORQUE_CONTROL, forces=tau.tolist(),
                                     physicsClientId=self.client)

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(3,) TCP position [m] and (4,) orientation quaternion (xyzw) in the world frame."""
        state = pb.getLinkState(self.body, self.tcp_link, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(state[4]), np.array(state[5])

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """PyBullet's inverse dynamics over the 9 movable joints (arm then fingers): (9,) [N m, N]."""
        return np.array(pb.calculateInverseDynamics(self.body, list(map(float, q)), list(map(float, dq)),
                                                    list(map(float, ddq)), physicsClientId=self.client))
