"""The arm executes primitives through the impedance controller; a tracking failure aborts and holds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from qdp_common.workspace import Workspace
from qdp_franka_sim.core.config import ClothParams, PhysicsConfig, SimConfig
from qdp_franka_sim.core.world import ClothWorld
from qdp_primitives.core.executor import HOME_TCP_M, ArmExecutor, FastExecutor
from qdp_primitives.core.impedance import ImpedanceConfig
from qdp_primitives.core.primitives import PrimitiveConfig, PrimitiveGoal

from arm_util import arm_sim_config, arm_world

CLOTH = ClothParams(0.4, 0.4, 0.2, 100.0, 0.15, 0.03, 0.8)
ARM = arm_sim_config(10)
SHORT = dataclasses.replace(PrimitiveConfig(), durations_s=(3.0,), settle_s=0.3)


def test_executors_refuse_the_wrong_world() -> None:
    with ClothWorld(SimConfig(physics=PhysicsConfig(grid_per_edge=6))) as world:
        world.reset(CLOTH)
        with pytest.raises(ValueError, match="with_arm = true"):
            ArmExecutor(world, SHORT, Workspace())
    with ClothWorld(dataclasses.replace(ARM, physics=PhysicsConfig(grid_per_edge=6, time_step_s=0.002))) as world:
        world.reset(CLOTH)
        with pytest.raises(ValueError, match="1 kHz"):
            ArmExecutor(world, SHORT, Workspace())
        with pytest.raises(ValueError, match="without the arm"):
            FastExecutor(world, SHORT, Workspace())


@pytest.mark.slow
def test_arm_folds_the_cloth_corner_and_tracks_the_plan() -> None:
    # 16^2: on coarser grids the bending springs open a fold again (see ClothRanges.bend_stiffness).
    with arm_world(16, CLOTH) as world:
        # The far corner (x = 0.71 m): near the base (x = 0.31 m) the forearm itself brushes the cloth.
        far = world.vertices().shape[0] - 1
        corner = world.vertices()[far].copy()
        place = corner + np.array([-0.15, -0.15, 0.0])
        result = ArmExecutor(world, SHORT, Workspace()).run(
            PrimitiveGoal("pick_and_place", corner, place, lift_height_m=0.1, duration_s=3.0))
        assert result.failure is None
        assert result.grasp_success and result.grasped_vertex == far
        assert result.released_at_m is not None
        assert np.linalg.norm(np.array(result.released_at_m[:2]) - place[:2]) < 0.01
        assert result.tracking_rms_m < 0.003 and result.tracking_max_m < 0.01
        assert world.panda is not None and np.abs(world.panda.joint_state().dq_rad_s).max() < 0.05
        # The fold stays (it flipped open while the open fingers still collided with the cloth: ClothWorld.reset).
        assert np.linalg.norm(world.vertices()[far][:2] - place[:2]) < 0.03


@pytest.mark.slow
def test_tracking_failure_aborts_the_primitive_and_the_arm_holds_still() -> None:
    strict = ImpedanceConfig(translational_stiffness_n_per_m=50.0, max_tracking_error_m=0.002)
    with ClothWorld(ARM) as world:
        world.reset(CLOTH)
        corner = world.vertices()[0].copy()
        executor = ArmExecutor(world, SHORT, Workspace(), impedance=strict)
        result = executor.run(PrimitiveGoal("drag", corner, corner + np.array([0.1, 0.0, 0.0]), duration_s=3.0))
        assert result.failure is not None and "beyond max_tracking_error_m" in result.failure
        assert world.panda is not None
        assert np.abs(world.panda.joint_state().dq_rad_s).max() < 0.05  # holding, not drifting


@pytest.mark.slow
def test_arm_missed_grasp_retreats_from_the_pick_not_the_place() -> None:
    # The planned retreat starts at the place, which the arm never reaches after a miss; playing it would make
    # the target jump 0.15 m and the controller abort with a tracking error.
    with ClothWorld(ARM) as world:
        world.reset(CLOTH)
        pick, place = np.array([0.45, -0.30, 0.0]), np.array([0.60, -0.30, 0.0])  # off the 0.4 m cloth
        executor = ArmExecutor(world, SHORT, Workspace())
        tcp: list[np.ndarray] = []
        result = executor.run(PrimitiveGoal("drag", pick, place, duration_s=3.0),
                              on_state=lambda q, _dq: tcp.append(executor.controller.tcp_pose(q)[0]))
        assert not result.grasp_success
        assert result.failure is None and result.home_failure is None
        assert result.tracking_max_m < 0.01
        path = np.array(tcp)
        above_pick = (np.linalg.norm(path[:, :2] - pick[:2], axis=1) < 0.01) & (path[:, 2] > 0.05)
        assert above_pick[len(path) // 3:].any()  # went up above the pick, after the descent
        assert np.linalg.norm(path[:, :2] - place[:2], axis=1).min() > 0.05  # never went to the place
        assert np.linalg.norm(path[-1] - np.array(HOME_TCP_M)) < 0.005  # and ended at home
