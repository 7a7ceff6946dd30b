"""The cloth's rest shape: a state laid in by vertex positions becomes the springs' rest shape (PyBullet's
resetMeshData), so crumpled starts are crumpled in place (`crumple_fresh`), also in a world with the arm. And a
cloth at rest does not fall asleep (Bullet's soft-body deactivation), so a grasp lifts the cloth, not one node.

A cloth crumpled in another world and laid in keeps its folds as its rest shape: the policy's first move gained
+0.061 instead of +0.228 on one cloth.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as pb
import pytest

from qdp_franka_sim.core.config import CrumpleConfig, PhysicsConfig, SimConfig
from qdp_franka_sim.core.gripper import FastGripper
from qdp_franka_sim.core.runner import SimRunner
from qdp_franka_sim.core.tasks import CrumpleFailed, crumple_fresh
from qdp_franka_sim.core.world import ClothWorld, max_edge_stretch

from arm_util import arm_sim_config

FAST = SimConfig(physics=PhysicsConfig(grid_per_edge=8, time_step_s=0.0025))
ARM = arm_sim_config(8, FAST)


def test_positions_laid_in_become_the_rest_shape() -> None:
    """The PyBullet behaviour behind it: a flat cloth laid in squeezed to 70 % or stretched to 120 % stays so."""
    with ClothWorld(FAST) as world:
        cloth = FAST.cloth.sample(np.random.default_rng(0))
        world.reset(cloth)
        flat = world.vertices()
        centre = flat.mean(axis=0)
        for scale in (0.7, 1.2):
            moved = flat.copy()
            moved[:, :2] = centre[:2] + scale * (flat[:, :2] - centre[:2])
            world.reset(cloth, moved)
            extent = np.ptp(world.vertices()[:, 0])
            world.run_for(1.0)
            assert np.ptp(world.vertices()[:, 0]) == pytest.approx(extent, rel=0.05), f"scale {scale}"


def test_crumpling_in_place_gives_the_same_cloth_with_or_without_the_arm() -> None:
    with ClothWorld(FAST) as fast, ClothWorld(ARM) as arm:
        a, steps_a = crumple_fresh(fast, np.random.default_rng(3))
        b, steps_b = crumple_fresh(arm, np.random.default_rng(3), time_step_s=FAST.physics.time_step_s)
        assert a == b and steps_a == steps_b and len(steps_a) >= 1
        np.testing.assert_array_equal(arm.vertices(), fast.vertices())
        assert fast.coverage() < 0.9  # crumpled
        assert arm.panda is not None and arm.config.physics.time_step_s == 0.001
        assert arm.time_s == pytest.approx(0.001)  # sim time starts after the crumpling, at the arm's step
        seen: list = []
        arm.reset(a, prepare=lambda w: seen.append(w.panda))
        assert seen == [None] and arm.panda is not None  # the preparation never sees the last episode's arm
        with pytest.raises(ValueError, match="preparation time step"):
            arm.reset(a, prepare=lambda w: None, prepare_time_step_s=0.5)


def _lift_and_lay(world: ClothWorld) -> float:
    """Lift the cloth by its node of largest x until it hangs free, lay it down moving towards -x, let go."""
    v = world.vertices()
    vid = int(np.argmax(v[:, 0]))
    gripper = FastGripper(world, v[vid])
    gripper.attach(vid)
    longer = max(world.cloth_params.width_m, world.cloth_params.length_m)
    gripper.travel(np.array([0.72, 0.0, longer + 0.05]), 0.3)
    world.run_for(1.5, lambda _i: gripper.move(gripper.tcp_position()))
    gripper.travel(np.array([0.72 - 0.8 * longer, 0.0, 0.02]), 0.3)
    gripper.release()
    world.run_for(1.0)
    return world.coverage()


def test_a_cloth_crumpled_in_place_unfolds_better_than_its_state_laid_in() -> None:
    gaps = []
    for seed in (3, 4, 5):
        with ClothWorld(FAST) as fresh, ClothWorld(FAST) as laid:
            cloth, _ = crumple_fresh(fresh, np.random.default_rng(seed))
            laid.reset(cloth, fresh.vertices())
            gaps.append(_lift_and_lay(fresh) - _lift_and_lay(laid))
    assert min(gaps) > 0.0 and np.mean(gaps) > 0.03, gaps  # measured: +4 to +10 pp


def test_sim_node_crumples_its_episode_in_place() -> None:
    """SimRunner's episode cloth is the one crumple_fresh makes from the seed in a world without the arm."""
    cfg = dataclasses.replace(ARM, crumple=CrumpleConfig(repetitions=(1, 1), settle_s=0.5))
    runner = SimRunner(cfg)
    try:
        info = runner.start_episode(11)
        with ClothWorld(dataclasses.replace(cfg, with_arm=False)) as fast:
            ranges = dataclasses.replace(cfg.cloth, width_m=None, length_m=None)
            cloth, _ = crumple_fresh(fast, np.random.default_rng(11), ranges)
            np.testing.assert_array_equal(runner.world.vertices(), fast.vertices())
        assert (info.cloth_width_m, info.cloth_length_m) == (cloth.width_m, cloth.length_m)
    finally:
        runner.close()


def test_a_cloth_that_cannot_be_crumpled_within_reach_is_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import qdp_franka_sim.core.tasks as tasks

    monkeypatch.setattr(tasks, "out_of_reach", lambda world: "crumpled cloth out of the robot's reach (forced)")
    cfg = dataclasses.replace(FAST, crumple=CrumpleConfig(repetitions=(1, 1), settle_s=0.2))
    redraws: list[str] = []
    with ClothWorld(cfg) as world, pytest.raises(CrumpleFailed, match="2 cloths in a row"):
        crumple_fresh(world, np.random.default_rng(0), max_redraws=1, on_redraw=redraws.append)
    assert len(redraws) == 2 and "out of the robot's reach" in redraws[0]


def test_a_torn_cloth_is_an_explosion() -> None:
    """One node 40 cm from its neighbours (a grasp from a sleeping cloth leaves one so, coverage 1.168, no error) ends
    the episode with an error that says the cloth tore; a crumpled cloth and its stretched edges do not."""
    from qdp_franka_sim.core.world import GUARD_MAX_STRETCH, ClothExplodedError

    with ClothWorld(FAST) as world:
        cloth, _ = crumple_fresh(world, np.random.default_rng(4))
        world.run_for(0.1)  # the guard checks a crumpled cloth every 10 steps: nothing to report
        torn = world.vertices()
        torn[0, :2] += 0.40
        with pytest.raises(ClothExplodedError, match=f"times its rest length.*GUARD_MAX_STRETCH = {GUARD_MAX_STRETCH}"):
            world.reset(cloth, torn)


def _rest_then_lift(allow_sleeping: bool) -> tuple[float | None, float, int]:
    """A crumpled cloth in the arm's world at its 1 ms step, at rest for 3 s with the arm braked, then its highest
    node lifted 15 cm: (when it fell asleep or None, the largest edge stretch after the lift, how many other nodes
    moved more than 1 cm)."""
    with ClothWorld(ARM) as world:
        crumple_fresh(world, np.random.default_rng(1), time_step_s=FAST.physics.time_step_s)
        if allow_sleeping:  # as PyBullet loads a soft body
            pb.changeDynamics(world.cloth_id, -1, activationState=pb.ACTIVATION_STATE_ENABLE_SLEEPING,
                              physicsClientId=world.client)
        assert world.panda is not None
        world.panda.brake()
        asleep, previous = None, world.vertices()
        for _ in range(3000):
            world.step(1)
            now = world.vertices()
            if asleep is None and np.array_equal(now, previous):  # a sleeping cloth's velocities are zeroed
                asleep = world.time_s
            previous = now
        vid = int(np.argmax(previous[:, 2]))
        gripper = FastGripper(world, previous[vid])
        gripper.attach(vid)
        gripper.travel(previous[vid] + np.array([0.0, 0.0, 0.15]), 0.15)
        after = world.vertices()
        assert world.grid is not None
        moved = int((np.delete(np.linalg.norm(after - previous, axis=1), vid) > 0.01).sum())
        return asleep, max_edge_stretch(after, world.grid), moved


def test_a_resting_cloth_does_not_fall_asleep_and_a_grasp_lifts_all_of_it() -> None:
    """A cloth lying still for more than 2 s (evaluation cloth 13 with the arm, before move 5) is not put to
    sleep: otherwise the grasp carries one node 40 cm out of a cloth that does not move (an edge at 11x its length)."""
    asleep, stretch, moved = _rest_then_lift(allow_sleeping=False)
    assert asleep is None and stretch < 1.5 and moved > 30, (asleep, stretch, moved)
    # the PyBullet behaviour that ClothWorld turns off: the same cloth, allowed to sleep, is asleep after about 2 s
    # (measured 2.0 s) and the lift pulls its node out of it
    asleep, stretch, moved = _rest_then_lift(allow_sleeping=True)
    assert asleep is not None and asleep < 2.9 and stretch > 2.0 and moved == 0, (asleep, stretch, moved)
