"""One arm path: a goal executed in-process by ArmExecutor (evaluation's `--with-arm`, the benches) and the same
goal executed by primitives_node driving sim_node over the lockstep (the real nodes, in one process as
arm_container composes them) give the same joint trajectory, the same grasp and the same coverage, from the
same cloth."""

from __future__ import annotations

import dataclasses
import random
import time

import numpy as np
import pytest

from qdp_common.workspace import Workspace

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SEED = 3
GRID = 8
GOAL_TIMEOUT_S = 300.0
# sim_node: no brakes while the gripper service answers, and few idle steps before the goal (each is replayed
# in-process); primitives_node: end the goal at once, the test reads the coverage from the sim itself.
SIM_PARAMS = (f"physics.grid_per_edge:={GRID}", f"seed:={SEED}", "node.command_timeout_s:=10.0",
              "node.tick_s:=0.5", "node.real_time_factor:=0.01")
PRIMITIVES_PARAMS = ("node.coverage_wait_s:=0.0",)


def _args(params: tuple[str, ...]) -> list[str]:
    from qdp_common.paths import config_dir

    cfg = config_dir()
    args = ["--ros-args"]
    for name in ("sim.yaml", "primitives.yaml", "bringup.yaml"):
        args += ["--params-file", str(cfg / name)]
    for p in params:
        args += ["-p", p]
    return args


def _goal():
    from qdp_primitives.core.primitives import PrimitiveGoal

    pick = np.array([0.50, 0.0, 0.0])  # the seed-3 cloth lies around the workspace's centre (0.5, 0)
    return PrimitiveGoal("dynamic", pick, pick + np.array([0.15, 0.0, 0.0]), mid_speed_mps=0.5)


def _on_primitives_node() -> dict:
    """The goal through sim_node + primitives_node: every joint state the controller was given from the start of
    the goal (stamp [ns], (7,) q [rad]), the final status, and the sim's coverage and step count at the end."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from qdp_bringup.ros.arm_container import LockstepLink
    from qdp_common.ros import qos
    from qdp_common.ros.joints import joint_state_arrays
    from qdp_franka_sim.ros.sim_node import SimNode
    from qdp_interfaces.msg import PrimitiveGoal as GoalMsg
    from qdp_interfaces.msg import PrimitiveStatus
    from qdp_primitives.ros.convert import goal_msg
    from qdp_primitives.ros.primitives_node import PrimitivesNode

    context = Context()
    rclpy.init(context=context, domain_id=random.randint(20, 99))
    nodes: list = []
    executor = SingleThreadedExecutor(context=context)
    try:
        primitives = PrimitivesNode(context=context, cli_args=_args(PRIMITIVES_PARAMS))
        nodes.append(primitives)
        sim = SimNode(context=context, cli_args=_args(SIM_PARAMS))
        nodes.append(sim)
        client = rclpy.create_node("arm_path_test", context=context)
        nodes.append(client)
        statuses: list = []
        client.create_subscription(PrimitiveStatus, "primitive_status", statuses.append, qos.EVENTS)
        pub = client.create_publisher(GoalMsg, "primitive_goal", qos.CONTROL)
        for node in nodes:
            executor.add_node(node)
        link = LockstepLink(sim.lockstep_port(), primitives.lockstep_port())
        states: list[tuple[int, np.ndarray]] = []
        link.observe_states(lambda msg: states.append(joint_state_arrays(msg)[:2]))

        def turn_until(done, timeout_s: float, what: str):
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
                link.pump(0.05)
                if (value := done()) is not None and value is not False:
                    return value
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")

        turn_until(lambda: pub.get_subscription_count() > 0 and primitives.state is not None, 60.0,
                   "primitives_node's goal subscription and a joint state")
        pub.publish(goal_msg(_goal(), "arm-path", 0))
        final = turn_until(lambda: next((s for s in statuses if s.goal_id == "arm-path" and s.state in (1, 3, 4)),
                                        None), GOAL_TIMEOUT_S, "the goal to end")
        running = next(s for s in statuses if s.goal_id == "arm-path" and s.state == PrimitiveStatus.RUNNING)
        start_ns = running.header.stamp.sec * 1_000_000_000 + running.header.stamp.nanosec
        run_states = [(stamp, q) for stamp, q in states if stamp >= start_ns]
        return {"final": final, "start_ns": start_ns, "states": run_states, "coverage": sim.runner.coverage(),
                "end_ns": sim.runner.time_ns}
    finally:
        executor.shutdown()
        for node in reversed(nodes):
            if hasattr(node, "close"):
                node.close()
            node.destroy_node()
        context.try_shutdown()


def _in_process(start_ns: int) -> dict:
    """The goal through ArmExecutor on the same cloth (SimRunner, as sim_node starts its episode), braked up to
    the sim time at which the goal started on the node."""
    from qdp_franka_sim.core.load import load_profiled_sim_config
    from qdp_franka_sim.core.runner import SimRunner
    from qdp_primitives.core.executor import ArmExecutor
    from qdp_primitives.core.load import load_primitives_config

    cfg = load_profiled_sim_config()
    cfg = dataclasses.replace(cfg, seed=SEED, physics=dataclasses.replace(cfg.physics, grid_per_edge=GRID))
    pcfg = load_primitives_config()
    runner = SimRunner(cfg)
    try:
        runner.start_episode(SEED)
        for _ in range(100_000):  # bounded: the node idles a few steps per wall tick before the goal
            if runner.time_ns >= start_ns:
                break
            runner.step(None)
        assert runner.time_ns == start_ns
        executor = ArmExecutor(runner.world, pcfg.primitives, Workspace(), impedance=pcfg.impedance)
        states: list[np.ndarray] = []
        result = executor.run(_goal(), on_state=lambda q, _dq: states.append(q.copy()))
        return {"result": result, "states": states, "coverage": runner.coverage(), "end_ns": runner.time_ns}
    finally:
        runner.close()


def test_one_goal_runs_the_same_in_process_and_on_primitives_node() -> None:
    node = _on_primitives_node()
    assert node["final"].state == 3, node["final"].reason  # SUCCEEDED
    local = _in_process(node["start_ns"])
    result = local["result"]
    assert result.failure is None and result.home_failure is None
    assert result.grasp_success and node["final"].grasp_success  # the goal exercises the grasp, both ways
    q_node = np.array([q for _stamp, q in node["states"]])
    q_local = np.array(local["states"])
    assert q_node.shape == q_local.shape and len(q_local) > 1000  # one joint state per control step, both ways
    # primitives_node plans the goal from the joint state at which it accepted it, a few braked steps before the
    # state it starts from (ArmExecutor plans from the latter): the braked arm moves by ~1e-9 rad meanwhile, and
    # the two trajectories part by no more than ~2e-6 rad (a different motion would part by far more).
    np.testing.assert_allclose(q_local[0], q_node[0], rtol=0.0, atol=0.0)
    np.testing.assert_allclose(q_local, q_node, rtol=0.0, atol=1e-5)
    assert local["end_ns"] == node["end_ns"]
    assert local["coverage"] == pytest.approx(node["coverage"], abs=1e-4)
    assert result.coverage_after == pytest.approx(local["coverage"], abs=1e-12)
    assert node["final"].tracking_max_m == pytest.approx(result.tracking_max_m, abs=1e-6)
