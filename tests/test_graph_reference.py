"""External mode over DDS: arm_container hosts sim_node and the stand-in of the robot's Cartesian impedance
controller, primitives_node (a process of its own, `controller:=external`) streams PoseStamped targets in the base
frame to `/cartesian_impedance_example_controller/equilibrium_pose` and monitors the arm from `joint_states`. A goal
runs to SUCCEEDED; when the stream stops mid-goal (primitives_node frozen with SIGSTOP) the stand-in holds the last
target, and primitives_node, once it runs again, fails the goal with the stalled stream as its reason."""

from __future__ import annotations

import os
import re
import signal
import time
from collections.abc import Iterator

import numpy as np
import pytest

from qdp_primitives.ros.goal_client import GoalClient

from graph_util import Proc, graph_env, raise_if_dead, spec, wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow]

GOAL_TIMEOUT_S = 300.0
TOPIC = "/cartesian_impedance_example_controller/equilibrium_pose"
MAX_GAP_S = 0.2
START_S = 180.0
"""Wall time for the robot's process to crumple its cloth and the nodes to meet (minutes on a loaded machine)."""


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from qdp_bringup.core.launch import arm_container_spec
    from qdp_common.paths import config_dir
    from qdp_common.ros import qos

    tmp = tmp_path_factory.mktemp("reference")
    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    cfg = config_dir()
    robot = Proc(arm_container_spec((cfg / "sim.yaml", cfg / "bringup.yaml"), ("physics.grid_per_edge:=8", "seed:=3"),
                                    controller="external"), tmp, env)
    primitives = Proc(spec("primitives_node", "qdp_primitives", ["primitives.yaml", "bringup.yaml"],
                           ["controller:=external", f"reference.max_gap_s:={MAX_GAP_S}"]), tmp, env)
    try:
        with GoalClient("reference_test_client", lambda: raise_if_dead(robot, primitives)) as client:
            seen: dict[str, list] = {"targets": [], "joints": []}
            client.node.create_subscription(PoseStamped, TOPIC, seen["targets"].append, qos.SENSOR)
            client.node.create_subscription(JointState, "joint_states", seen["joints"].append, qos.SENSOR)
            client.wait(lambda: client.episodes and client.pub.get_subscription_count() > 0 and seen["joints"],
                        "the episode, primitives_node's goal subscription and the joint states", START_S)
            yield {"client": client, "spin": client.spin, "statuses": client.statuses, "primitives": primitives,
                   "robot": robot, **seen}
    finally:
        primitives.stop()
        robot.stop()


def _final(graph: dict, goal_id: str):
    return graph["client"].result(goal_id, GOAL_TIMEOUT_S)


def _tcp(msg) -> np.ndarray:
    from qdp_common.ros.joints import joint_state_arrays
    from qdp_primitives.core.impedance import CartesianImpedanceController

    return CartesianImpedanceController().tcp_pose(joint_state_arrays(msg, "panda")[1])[0]


def _spin_for(spin, wall_s: float) -> None:
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        spin()


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec / 1e9


def _position(pose) -> np.ndarray:
    p = pose.pose.position
    return np.array([p.x, p.y, p.z])


def test_a_goal_streams_pose_targets_and_succeeds(graph: dict) -> None:
    from qdp_primitives.core.primitives import PrimitiveGoal

    pick = np.array([0.50, 0.0, 0.0])
    graph["client"].send(PrimitiveGoal("dynamic", pick, pick + np.array([0.15, 0.0, 0.0]), mid_speed_mps=0.3),
                         "streamed")
    done = _final(graph, "streamed")
    assert done.state == 3, done.reason  # SUCCEEDED
    assert done.progress == pytest.approx(1.0) and done.tracking_max_m < 0.05
    assert 0 < done.coverage_after <= 1.05
    targets = graph["targets"]
    assert len(targets) > 100 and {t.header.frame_id for t in targets} == {"panda_link0"}
    stamps = np.array([t.header.stamp.sec * 10**9 + t.header.stamp.nanosec for t in targets])
    assert (np.diff(stamps) >= 0).all()
    log = wait_for(graph["spin"], lambda: re.search(r"goal streamed SUCCEEDED: .* (\d+) pose targets at ([\d.]+) Hz "
                                                    r"of robot time", graph["primitives"].output()), 30.0,
                   "primitives_node's summary line")
    # this test's reader keeps the newest 2 (SENSOR QoS): on a loaded machine it can miss a few of the node's targets
    assert 0.9 * int(log[1]) <= len(targets) <= int(log[1]) and 20.0 < float(log[2]) <= 101.0


def test_a_stream_that_stops_mid_goal_is_held_and_fails_the_goal(graph: dict) -> None:
    from qdp_primitives.core.primitives import PrimitiveGoal

    spin, statuses = graph["spin"], graph["statuses"]
    pick = np.array([0.45, -0.05, 0.0])
    graph["client"].send(PrimitiveGoal("drag", pick, pick + np.array([0.15, 0.05, 0.0]), duration_s=10.0), "stalled")
    wait_for(spin, lambda: any(s.goal_id == "stalled" and s.state == 2 and s.progress > 0.3 for s in statuses),
             GOAL_TIMEOUT_S, "the drag to be under way")
    _tcp(graph["joints"][-1])  # loads the model now, not while primitives_node is stopped
    os.kill(graph["primitives"].popen.pid, signal.SIGSTOP)
    try:
        _spin_for(spin, 0.5)  # the targets already on their way arrive
        last = graph["targets"][-1]
        graph["joints"].clear()
        # Until the robot has run on for twice MAX_GAP_S, within primitives_node's state timeout (5 s of wall time).
        end, joints = time.monotonic() + 3.5, graph["joints"]
        while time.monotonic() < end and not (joints and _stamp(joints[-1]) - _stamp(joints[0]) > 2 * MAX_GAP_S):
            spin()
        stream_stopped = graph["targets"][-1] is last
        joints = list(graph["joints"])
    finally:
        os.kill(graph["primitives"].popen.pid, signal.SIGCONT)
    assert stream_stopped, "a target arrived while primitives_node was stopped"
    assert _stamp(joints[-1]) - _stamp(joints[0]) > MAX_GAP_S, "the robot did not run on while the stream stopped"
    held = [np.linalg.norm(_tcp(m) - _position(last)) for m in joints[-10:]]
    assert len(joints) > 10 and max(held) < 0.005, held
    done = _final(graph, "stalled")
    assert done.state == 4 and "reference stream stalled" in done.reason, done.reason  # FAILED
    before = _tcp(graph["joints"][-1])
    graph["joints"].clear()
    wait_for(spin, lambda: len(graph["joints"]) > 30, 30.0, "joint states after the goal")
    assert np.linalg.norm(_tcp(graph["joints"][-1]) - before) < 0.005  # still holding
