"""External mode's core without ROS: the stream's rate, lead and frame (qdp_primitives.core.reference), the robot
controller's stand-in holding its last target on a Pinocchio-integrated arm, the parameter's refusals, and (slow)
the same goals from the same starts in both modes in process, their coverage level."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from qdp_common.core.robot import HOME_Q
from qdp_common.workspace import Workspace
from qdp_primitives.core.impedance import ImpedanceConfig
from qdp_primitives.core.load import PrimitivesNodeConfig
from qdp_primitives.core.primitives import PrimitiveConfig, PrimitiveGoal
from qdp_primitives.core.reference import (
    EQUILIBRIUM_POSE_TOPIC,
    HeldTargetController,
    PoseTarget,
    ReferenceConfig,
    ReferenceLaw,
    base_frame,
)
from qdp_primitives.core.stepper import R_TCP_DOWN, PrimitiveRun, Torque

Q0 = np.array(HOME_Q)


def test_the_defaults_match_franka_ros2s_example_controller_and_rate() -> None:
    cfg = PrimitivesNodeConfig()
    assert cfg.controller == "internal"
    assert cfg.reference.topic == EQUILIBRIUM_POSE_TOPIC == "/cartesian_impedance_example_controller/equilibrium_pose"
    assert ReferenceConfig(rate_hz=200.0).period_s == pytest.approx(0.005)
    assert base_frame("panda") == "panda_link0" and base_frame("fr3") == "fr3_link0"


@pytest.mark.parametrize(("field", "value", "message"), [
    ("rate_hz", 0.0, r"reference.rate_hz = 0.0 .*\[1.0, 1000.0\]"),
    ("topic", "", "reference.topic = '' must be a non-empty topic name"),
    ("max_gap_s", -1.0, "reference.max_gap_s"),
])
def test_bad_reference_settings_are_refused_by_name(field: str, value: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ReferenceConfig(**{field: value})


def test_the_run_streams_one_pose_target_per_period() -> None:
    law = ReferenceLaw(ReferenceConfig(rate_hz=50.0))
    goal = PrimitiveGoal("drag", np.array([0.45, 0.0, 0.0]), np.array([0.55, 0.0, 0.0]), duration_s=10.0)
    run = PrimitiveRun(goal, PrimitiveConfig(), Workspace(), law, Q0)
    first = run.start(Q0, np.zeros(7))
    assert isinstance(first, PoseTarget) and not isinstance(first, Torque)
    assert run.dt_s == pytest.approx(0.02)
    total = sum(math.ceil(s.duration_s / 0.02 - 1e-9) for s in run.trajectory.segments)
    assert run.stats.steps_planned >= total  # the segments, then the move home and the settling, at 50 Hz
    assert np.allclose(first.R_base_tcp, R_TCP_DOWN, atol=1e-6)


def test_the_lead_is_the_controllers_lag() -> None:
    v, a = np.array([0.2, -0.1, 0.05]), np.array([0.5, 0.0, -0.3])
    unit = ReferenceLaw(ReferenceConfig(stiffness_n_per_m=1000.0, damping_ratio=1.0, mass_scaled_damping=False))
    assert np.allclose(unit.lead_m(Q0, v, None), 2.0 / math.sqrt(1000.0) * v)  # D v / K, D = 2 sqrt(K)
    law = ReferenceLaw(ReferenceConfig())
    k = law.kinematics
    jac = pin.computeFrameJacobian(k.model, k.model.createData(), Q0, k._tcp, pin.LOCAL_WORLD_ALIGNED)
    lam = np.linalg.inv(jac @ pin.computeMinverse(k.model, k.model.createData(), Q0) @ jac.T)[:3, :3]
    expected = (2.0 * np.sqrt(1500.0 * lam.diagonal()) * v + lam @ a) / 1500.0
    assert np.allclose(law.lead_m(Q0, v, a), expected, rtol=1e-4)
    assert 0.1 < np.linalg.norm(law.lead_m(Q0, v, None)) / np.linalg.norm(v) < 0.2  # about 0.1-0.17 s here
    target = law.compute(Q0, np.zeros(7), law.tcp_pose(Q0)[0], v, a, R_TCP_DOWN)
    assert np.allclose(target.position_m, law.tcp_pose(Q0)[0] + expected)
    unled = ReferenceLaw(ReferenceConfig(lead=False))
    assert np.allclose(unled.compute(Q0, np.zeros(7), law.tcp_pose(Q0)[0], v, a, R_TCP_DOWN).position_m,
                       law.tcp_pose(Q0)[0])


def test_pose_targets_are_in_the_base_frame_and_round_trip() -> None:
    R = pin.rpy.rpyToMatrix(3.0, -0.2, 0.4)
    target = PoseTarget(np.array([0.4, 0.1, 0.2]), R)
    quat = target.quaternion_xyzw
    assert quat[3] >= 0 and np.linalg.norm(quat) == pytest.approx(1.0)
    back = PoseTarget.from_pose(target.position_m, quat, "fr3_link0", "fr3")
    assert np.allclose(back.R_base_tcp, R) and np.allclose(back.position_m, target.position_m)
    with pytest.raises(ValueError, match="expected the robot's base frame 'panda_link0'"):
        PoseTarget.from_pose(target.position_m, quat, "world", "panda")
    with pytest.raises(ValueError, match="expected a unit quaternion"):
        PoseTarget.from_pose(target.position_m, 2 * quat, "panda_link0", "panda")


def _simulate(controller: HeldTargetController, q: np.ndarray, dq: np.ndarray, steps: int,
              on_step=None) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the arm's rigid-body dynamics (Pinocchio's ABA, semi-implicit Euler at the law's period) under
    the torque the robot applies: the stand-in's effort plus the robot's gravity compensation."""
    model, data, dt = controller.law.model, controller.law.model.createData(), controller.law.dt_s
    for i in range(steps):
        if on_step is not None:
            on_step(i)
        dq = dq + dt * pin.aba(model, data, q, dq, controller.robot_torque(q, dq))
        q = q + dt * dq
    return q, dq


def test_the_stand_in_leaves_gravity_to_the_robot_and_holds_the_last_target() -> None:
    robot = HeldTargetController()
    q, dq = Q0.copy(), np.zeros(7)
    assert np.allclose(robot.robot_torque(q, dq) - robot.effort(q, dq), robot.law.gravity_torque(q))
    start, R = robot.law.tcp_pose(q)
    # Stream a 0.1 m line at 100 Hz for 1 s, then nothing: the controller keeps the last target.
    line = [start + np.array([0.1 * min(1.0, (i + 1) / 100), 0.0, 0.0]) for i in range(100)]

    def stream(i: int) -> None:
        if i % 10 == 0 and i // 10 < len(line):
            robot.set_target(PoseTarget(line[i // 10], R))

    q, dq = _simulate(robot, q, dq, 3000, stream)
    assert robot.targets == 100
    assert np.linalg.norm(robot.law.tcp_pose(q)[0] - line[-1]) < 0.002
    assert np.abs(dq).max() < 0.01


def test_the_lead_cuts_the_lag_of_a_moving_target() -> None:
    law = ReferenceLaw(ReferenceConfig())
    start, R = law.tcp_pose(Q0)
    v = np.array([0.0, 0.1, 0.0])

    def lag(lead: bool) -> float:
        ref = ReferenceLaw(dataclasses.replace(ReferenceConfig(), lead=lead))
        robot, state, errors = HeldTargetController(), [Q0.copy(), np.zeros(7)], []
        for k in range(150):  # 1.5 s at 0.1 m/s, one target per 10 ms
            plan = start + v * (k + 1) * 0.01
            robot.set_target(ref.compute(state[0], state[1], plan, v, None, R))
            state[:] = _simulate(robot, state[0], state[1], 10)
            errors.append(np.linalg.norm(law.tcp_pose(state[0])[0] - plan))
        return float(np.mean(errors[100:]))  # steady motion

    unled, led = lag(False), lag(True)
    assert unled > 0.01 and led < 0.25 * unled, (unled, led)


def test_an_invalid_controller_parameter_is_one_clear_error() -> None:
    exe = [sys.executable, "-m", "qdp_primitives.ros.primitives_node", "--ros-args", "-p", "controller:=torque"]
    done = subprocess.run(exe, capture_output=True, text=True, timeout=60, env={**os.environ, "QDP_CHECK_ONLY": "1"})
    assert done.returncode == 2
    assert "controller: 'torque' is not one of ['internal', 'external']" in done.stderr


@pytest.mark.slow
def test_the_same_goals_from_the_same_starts_leave_the_cloth_level_in_both_modes() -> None:
    from qdp_franka_sim.core.config import ClothParams, PhysicsConfig, SimConfig
    from qdp_franka_sim.core.world import ClothWorld
    from qdp_primitives.core.executor import ARM_TIME_STEP_S, ArmExecutor

    cloth = ClothParams(0.4, 0.4, 0.2, 100.0, 0.15, 0.03, 0.8)
    arm = SimConfig(with_arm=True, physics=PhysicsConfig(grid_per_edge=10, time_step_s=ARM_TIME_STEP_S))
    short = dataclasses.replace(PrimitiveConfig(), durations_s=(3.0,), settle_s=0.3)
    goals = [lambda w: PrimitiveGoal("drag", w.vertices()[0], w.vertices()[0] + [0.15, 0.0, 0.0], duration_s=3.0),
             lambda w: PrimitiveGoal("pick_and_place", w.vertices()[-1], w.vertices()[-1] + [-0.15, -0.1, 0.0],
                                     lift_height_m=0.1, duration_s=3.0),
             lambda w: PrimitiveGoal("dynamic", np.array([0.5, 0.0, 0.0]), np.array([0.65, 0.0, 0.0]),
                                     mid_speed_mps=0.5)]
    after: dict[str, list[float]] = {}
    for mode in ("internal", "external"):
        after[mode] = []
        for make in goals:
            with ClothWorld(arm) as world:
                world.reset(cloth)
                result = ArmExecutor(world, short, Workspace(), ImpedanceConfig(), controller=mode).run(make(world))
                assert result.failure is None and result.grasp_success, (mode, result.failure)
                assert result.tracking_max_m < 0.04
                after[mode].append(result.coverage_after)
    gaps = np.abs(np.subtract(after["internal"], after["external"]))
    assert gaps.mean() < 0.02, after
