"""PrimitiveRun in-process on the arm: a pick-and-place holds the cloth and ends at home; a missed grasp goes
straight up and home; an abort opens the gripper and the arm holds still."""

from __future__ import annotations

import numpy as np
import pytest

from qdp_franka_sim.core.config import ClothParams
from qdp_franka_sim.core.gripper import ArmGripper
from qdp_franka_sim.core.load import load_sim_config
from qdp_primitives.core.in_process import run_in_world
from qdp_primitives.core.load import load_primitives_config
from qdp_primitives.core.primitives import GoalError, PrimitiveGoal
from qdp_primitives.core.stepper import HOME_TCP_M, ExecutionConfig, Gripper, PrimitiveRun, Torque

import arm_util
from arm_util import impedance_controller

pytestmark = pytest.mark.slow


@pytest.fixture
def arm_world():
    with arm_util.arm_world(8, ClothParams(0.4, 0.4, 0.2, 80.0, 0.1, 0.02, 0.8), load_sim_config()) as world:
        yield world, ArmGripper(world), load_primitives_config()


def _run(world, gripper, pcfg, goal) -> tuple:
    controller = impedance_controller(config=pcfg.impedance)
    run = PrimitiveRun(goal, pcfg.primitives, world.config.workspace, controller, world.panda.joint_state().q_rad)
    return run, run_in_world(run, world, gripper)


def test_pick_and_place_holds_the_cloth_and_ends_at_home(arm_world) -> None:
    world, gripper, pcfg = arm_world
    corner = world.vertices()[-1].copy()
    pick = np.array([min(corner[0], 0.70), corner[1], 0.0])
    run, stats = _run(world, gripper, pcfg, PrimitiveGoal("pick_and_place", pick, np.array([0.5, 0.0, 0.0]),
                                                            lift_height_m=0.1, duration_s=10.0))
    assert stats.failure is None and stats.grasp_success and stats.progress == 1.0
    assert stats.tracking_max_m < 0.01
    assert np.linalg.norm(world.panda.tcp_pose()[0] - np.array(HOME_TCP_M)) < 0.005
    assert not gripper.is_holding


def test_missed_grasp_goes_up_and_home_without_failing(arm_world) -> None:
    world, gripper, pcfg = arm_world
    run, stats = _run(world, gripper, pcfg, PrimitiveGoal("dynamic", np.array([0.32, -0.33, 0.0]),
                                                            np.array([0.45, -0.33, 0.0]), mid_speed_mps=0.5))
    assert stats.failure is None and not stats.grasp_success
    assert "semicircle" not in stats.steps_per_phase and "retreat" in stats.steps_per_phase
    assert np.linalg.norm(world.panda.tcp_pose()[0] - np.array(HOME_TCP_M)) < 0.005


def test_abort_opens_the_gripper_and_holds(arm_world) -> None:
    world, gripper, pcfg = arm_world
    controller = impedance_controller(config=pcfg.impedance)
    goal = PrimitiveGoal("dynamic", np.array([0.5, 0.0, 0.0]), np.array([0.6, 0.0, 0.0]), mid_speed_mps=0.5)
    run = PrimitiveRun(goal, pcfg.primitives, world.config.workspace, controller, world.panda.joint_state().q_rad)
    js = world.panda.joint_state()
    request = run.start(js.q_rad, js.dq_rad_s)
    for _ in range(300):
        world.panda.apply_torques(request.torque_nm)
        world.step(1)
        js = world.panda.joint_state()
        request = run.send_state(js.q_rad, js.dq_rad_s)
    run.abort("cancelled by the test")
    assert request is not None
    request = run.send_state(js.q_rad, js.dq_rad_s)
    assert isinstance(request, Gripper) and not request.close
    held = world.panda.tcp_pose()[0]
    request = run.send_gripper(False)
    steps = 0
    while request is not None:
        assert isinstance(request, Torque)
        world.panda.apply_torques(request.torque_nm)
        world.step(1)
        js = world.panda.joint_state()
        request = run.send_state(js.q_rad, js.dq_rad_s)
        steps += 1
    assert run.stats.failure.startswith("approach: cancelled by the test")
    assert steps == 1000 and np.linalg.norm(world.panda.tcp_pose()[0] - held) < 0.01


def test_bad_goal_is_refused_before_anything_runs(arm_world) -> None:
    world, _gripper, pcfg = arm_world
    controller = impedance_controller(config=pcfg.impedance)
    with pytest.raises(GoalError, match="outside"):
        PrimitiveRun(PrimitiveGoal("drag", np.array([0.1, 0.0, 0.0]), np.array([0.5, 0.0, 0.0]), duration_s=10.0),
                     pcfg.primitives, world.config.workspace, controller, world.panda.joint_state().q_rad)
    with pytest.raises(ValueError, match=r"node.state_timeout_s = 0.0 must be within"):
        ExecutionConfig(state_timeout_s=0.0)
