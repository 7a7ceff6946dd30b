"""qdp_franka_sim.core.panda: PyBullet's Panda against Pinocchio (the reference), and torque control."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from qdp_franka_sim.core.config import ClothParams, PhysicsConfig
from qdp_franka_sim.core.panda import FINGER_OPEN_M, HOME_Q, PandaBody
from qdp_franka_sim.core.world import ClothWorld

import arm_util

DT_S = 0.001
FINGERS = np.array([FINGER_OPEN_M, FINGER_OPEN_M])


@pytest.fixture(scope="module")
def robot() -> pin.RobotWrapper:
    import example_robot_data

    return example_robot_data.load("panda")


@pytest.fixture(scope="module")
def client() -> Iterator[int]:
    cid = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, -9.81, physicsClientId=cid)
    pb.setTimeStep(DT_S, physicsClientId=cid)
    yield cid
    pb.disconnect(cid)


@pytest.fixture(scope="module")
def panda(client: int) -> PandaBody:
    return PandaBody(client)


@pytest.fixture
def at_home(panda: PandaBody) -> PandaBody:
    panda.reset(HOME_Q)
    return panda


def random_states(robot: pin.RobotWrapper, n: int, seed: int) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    model = robot.model
    for _ in range(n):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        dq = rng.uniform(-1.0, 1.0, model.nv) * model.velocityLimit
        ddq = rng.uniform(-10.0, 10.0, model.nv)
        yield q, dq, ddq


def test_models_have_the_same_joints(robot: pin.RobotWrapper, panda: PandaBody) -> None:
    assert robot.model.nq == robot.model.nv == 9 == len(panda.movable_joints)
    pin_names = [robot.model.names[i] for i in range(1, robot.model.njoints)]
    pb_names = [pb.getJointInfo(panda.body, j, physicsClientId=panda.client)[1].decode() for j in panda.movable_joints]
    assert pb_names == pin_names


def test_inverse_dynamics_matches_pinocchio_rnea(robot: pin.RobotWrapper, panda: PandaBody) -> None:
    worst = 0.0
    for q, dq, ddq in random_states(robot, 20, seed=0):
        tau_pb = panda.inverse_dynamics(q, dq, ddq)
        tau_pin = pin.rnea(robot.model, robot.data, q, dq, ddq)
        np.testing.assert_allclose(tau_pb, tau_pin, atol=1e-6)
        worst = max(worst, float(np.abs(tau_pin).max()))
    assert worst > 10.0  # the states exercise real torques, not a trivially small case


def test_gravity_torques_at_home_match_pinocchio(robot: pin.RobotWrapper, panda: PandaBody) -> None:
    q = np.r_[HOME_Q, FINGERS]
    g_pin = pin.computeGeneralizedGravity(robot.model, robot.data, q)
    g_pb = panda.inverse_dynamics(q, np.zeros(9), np.zeros(9))
    np.testing.assert_allclose(g_pb, g_pin, atol=1e-6)
    assert abs(g_pin[3]) > 10.0  # the elbow carries the forearm


def test_home_posture_is_the_reference_posture(robot: pin.RobotWrapper, at_home: PandaBody) -> None:
    # example-robot-data's SRDF rounds the angles to 4-5 digits (1.5707 for pi/2).
    np.testing.assert_allclose(at_home.joint_state().q_rad, robot.q0[:7], atol=2e-4)
    np.testing.assert_array_equal(at_home.joint_state().dq_rad_s, np.zeros(7))


def pin_tcp(robot: pin.RobotWrapper, q: np.ndarray) -> pin.SE3:
    pin.framesForwardKinematics(robot.model, robot.data, q)
    return robot.data.oMf[robot.model.getFrameId("panda_hand_tcp")]


def test_tcp_pose_at_home_matches_pinocchio(robot: pin.RobotWrapper, at_home: PandaBody) -> None:
    pos, quat = at_home.tcp_pose()
    ref = pin_tcp(robot, np.r_[HOME_Q, FINGERS])
    np.testing.assert_allclose(pos, ref.translation, atol=1e-6)
    np.testing.assert_allclose(np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3), ref.rotation, atol=1e-6)
    # The ready posture: TCP about 0.31 m in front of the base, 0.49 m up, pointing down.
    np.testing.assert_allclose(pos, [0.3069, 0.0, 0.4869], atol=1e-3)
    np.testing.assert_allclose(ref.rotation[:, 2], [0.0, 0.0, -1.0], atol=1e-6)


def test_tcp_pose_matches_pinocchio_in_random_postures(robot: pin.RobotWrapper, panda: PandaBody) -> None:
    for q, _, _ in random_states(robot, 10, seed=1):
        panda.reset(q[:7])
        pos, quat = panda.tcp_pose()
        ref = pin_tcp(robot, np.r_[q[:7], FINGERS])
        np.testing.assert_allclose(pos, ref.translation, atol=1e-6)
        np.testing.assert_allclose(np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3), ref.rotation, atol=1e-6)


def run_torque_loop(panda: PandaBody, duration_s: float, torque: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """Step the client for `duration_s` applying `torque(q)` each step; return the (7,) joint displacement."""
    q0 = panda.joint_state().q_rad
    for _ in range(round(duration_s / DT_S)):
        panda.apply_torques(torque(panda.joint_state().q_rad))
        pb.stepSimulation(physicsClientId=panda.client)
    return panda.joint_state().q_rad - q0


def test_gravity_compensation_holds_the_arm(robot: pin.RobotWrapper, at_home: PandaBody) -> None:
    def gravity(q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(robot.model, robot.data, np.r_[q, FINGERS])[:7]

    moved = run_torque_loop(at_home, 0.5, gravity)
    assert np.abs(moved).max() < 1e-3


def test_zero_torque_lets_the_arm_fall(at_home: PandaBody) -> None:
    moved = run_torque_loop(at_home, 0.5, lambda q: np.zeros(7))
    assert abs(moved[1]) > 0.05 or abs(moved[3]) > 0.05
    assert np.abs(moved).max() > 0.2  # it falls, not creeps: about 0.3 rad at joint 2 in 0.5 s


def test_torques_last_one_step_only(robot: pin.RobotWrapper, at_home: PandaBody) -> None:
    g = pin.computeGeneralizedGravity(robot.model, robot.data, np.r_[HOME_Q, FINGERS])[:7]
    at_home.apply_torques(g)
    for _ in range(300):
        pb.stepSimulation(physicsClientId=at_home.client)
    assert np.abs(at_home.joint_state().q_rad - HOME_Q).max() > 0.05  # the command was not held


def test_apply_torques_and_reset_reject_bad_input(at_home: PandaBody) -> None:
    with pytest.raises(ValueError, match="7 finite values"):
        at_home.apply_torques(np.zeros(6))
    with pytest.raises(ValueError, match="7 finite values"):
        at_home.apply_torques(np.array([0, 0, 0, np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="7 finite joint angles"):
        at_home.reset(np.zeros(9))


# --- the arm inside the cloth world ------------------------------------------------------------------------
@pytest.fixture
def arm_world() -> Iterator[ClothWorld]:
    cloth = ClothParams(0.5, 0.5, 0.2, 30.0, 5.0, 0.03, 0.8)
    with arm_util.arm_world(8, cloth, time_step_s=PhysicsConfig().time_step_s) as world:
        yield world


def test_arm_is_at_rest_after_world_reset(arm_world: ClothWorld) -> None:
    # Regression: reset's renderer-settling step once ran with the arm loaded and unpowered (dq 0.08 rad/s).
    assert arm_world.panda is not None
    state = arm_world.panda.joint_state()
    np.testing.assert_allclose(state.dq_rad_s, 0.0, atol=1e-6)
    np.testing.assert_allclose(state.q_rad, HOME_Q, atol=1e-6)


def test_gravity_compensation_holds_the_arm_in_the_cloth_world(robot: pin.RobotWrapper,
                                                               arm_world: ClothWorld) -> None:
    panda = arm_world.panda
    assert panda is not None

    def hold(_i: int) -> None:
        q = np.r_[panda.joint_state().q_rad, FINGERS]
        panda.apply_torques(pin.computeGeneralizedGravity(robot.model, robot.data, q)[:7])

    arm_world.run_for(0.5, hold)
    assert np.abs(panda.joint_state().q_rad - HOME_Q).max() < 1e-3
    arm_world.run_for(0.5)  # no torque: it falls
    moved = panda.joint_state().q_rad - HOME_Q
    assert abs(moved[1]) > 0.05 or abs(moved[3]) > 0.05
