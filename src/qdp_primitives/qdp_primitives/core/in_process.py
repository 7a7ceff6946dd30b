"""A PrimitiveRun driven in this process on a simulated arm: one physics step per Torque, as sim_node steps once
per torque command over the lockstep.

The world and its gripper are injected (`ArmWorld`, `ArmGripper`: what qdp_franka_sim's ClothWorld and ArmGripper
offer), so this module imports no simulator: ArmExecutor (qdp_primitives.core.executor), the benchmarks and the
tests pass the simulator in.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from qdp_common.core.robot import GraspResult
from qdp_primitives.core.reference import HeldTargetController, PoseTarget
from qdp_primitives.core.stepper import PrimitiveRun, RunStats, Torque


class ArmJointState(Protocol):
    """The arm's (7,) joint positions [rad] and velocities [rad/s]."""

    q_rad: np.ndarray
    dq_rad_s: np.ndarray


class ArmBody(Protocol):
    """The simulated arm (qdp_franka_sim.core.panda.PandaBody)."""

    def joint_state(self) -> ArmJointState:
        """The arm's current joint state."""

    def apply_torques(self, tau_nm: np.ndarray) -> None:
        """Command (7,) joint torques [N m] for the next physics step."""


class ArmWorld(Protocol):
    """A physics world with the arm in it (qdp_franka_sim.core.world.ClothWorld built with the arm)."""

    @property
    def panda(self) -> ArmBody | None:
        """The arm, None in a world without one."""

    def step(self, n_steps: int = 1) -> None:
        """Advance the physics `n_steps` steps."""


class ArmGripper(Protocol):
    """The arm's gripper in that world (qdp_franka_sim.core.gripper.ArmGripper)."""

    def grasp(self) -> GraspResult:
        """Close on the cloth at the TCP."""

    def release(self) -> None:
        """Open (let go of whatever is held)."""


class RunListener:
    """What `run_in_world` shows a caller that measures the run (ArmExecutor); each hook does nothing here."""

    def on_state(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> None:
        """A joint state (7,) [rad], (7,) [rad/s] given to the run: the start's, then one after every Torque."""

    def on_grasp(self, result: GraspResult) -> None:
        """The gripper has just closed with `result`."""

    def on_release(self) -> None:
        """The gripper is about to open (at the release, or after an abort: `run.stats.failure` then says why)."""


def run_in_world(run: PrimitiveRun, world: ArmWorld, gripper: ArmGripper, listener: RunListener | None = None,
                 robot: HeldTargetController | None = None) -> RunStats:
    """Execute `run` in-process on a world with the arm and its gripper: one physics step per Torque,
    as sim_node steps once per torque command over the lockstep. External mode (the run's controller a
    ReferenceLaw): each PoseTarget goes to `robot`, the robot's controller, which drives the arm for the
    stream period (its 1 kHz law, one physics step each), then the joint state goes back to the run."""
    listen = listener or RunListener()
    panda = world.panda
    if panda is None:
        raise ValueError("run_in_world needs a world with the arm (SimConfig.with_arm = true)")
    js = panda.joint_state()
    listen.on_state(js.q_rad, js.dq_rad_s)
    request = run.start(js.q_rad, js.dq_rad_s)
    while request is not None:
        if isinstance(request, Torque):
            panda.apply_torques(request.torque_nm)
            world.step(1)
            js = panda.joint_state()
            listen.on_state(js.q_rad, js.dq_rad_s)
            request = run.send_state(js.q_rad, js.dq_rad_s)
        elif isinstance(request, PoseTarget):
            if robot is None:
                raise ValueError("the run streams pose targets (external mode): pass the robot's controller")
            robot.set_target(request)
            for _ in range(max(1, round(run.dt_s / robot.law.dt_s))):
                js = panda.joint_state()
                panda.apply_torques(robot.robot_torque(js.q_rad, js.dq_rad_s))
                world.step(1)
            js = panda.joint_state()
            listen.on_state(js.q_rad, js.dq_rad_s)
            request = run.send_state(js.q_rad, js.dq_rad_s)
        elif request.close:
            result = gripper.grasp()
            listen.on_grasp(result)
            request = run.send_gripper(result.success)
        else:
            listen.on_release()
            gripper.release()
            request = run.send_gripper(False)
    return run.stats
