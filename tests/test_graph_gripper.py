"""The real stack's gripper and joint-state interfaces in the sim, over DDS: arm_container with
`robot.joint_prefix` fr3 (franka_ros2's Jazzy naming) serves franka_gripper's three actions with franka_msgs' exact
types and fields; a grasp, a move and a homing by hand get franka_gripper's answers; a P-n-P goal runs through
primitives_node, which grasps and releases with those actions; joint states come by name with the fingers; a
primitives_node that expects another prefix fails the running goal and rejects the next, naming the missing joints,
and no torque answers."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from qdp_primitives.ros.goal_client import GoalClient

from graph_util import arm_container, graph_env, raise_if_dead, wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow]

GOAL_TIMEOUT_S = 300.0
FR3_ARM = [f"fr3_joint{i}" for i in range(1, 8)]
ACTIONS = {"/franka_gripper/grasp": "franka_msgs/action/Grasp", "/franka_gripper/move": "franka_msgs/action/Move",
           "/franka_gripper/homing": "franka_msgs/action/Homing"}


@pytest.fixture(scope="module")
def cell(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    import os

    from sensor_msgs.msg import JointState, PointCloud2

    from qdp_common.ros import qos

    tmp = tmp_path_factory.mktemp("gripper")
    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    proc = arm_container(tmp, env, ("physics.grid_per_edge:=8", "seed:=3", "robot.joint_prefix:=fr3"),
                         ("robot.joint_prefix:=fr3",))
    try:
        with GoalClient("gripper_test_client", lambda: raise_if_dead(proc)) as client:
            node = client.node
            got: dict = {}
            node.create_subscription(PointCloud2, "cloth/points", lambda m: got.__setitem__("cloth", m), qos.SENSOR)
            node.create_subscription(JointState, "joint_states", lambda m: got.__setitem__("joint_state", m),
                                     qos.SENSOR)
            yield {"proc": proc, "node": node, "executor": client.executor, "spin": client.spin, "got": got,
                   "client": client}
    finally:
        proc.stop()


def test_franka_msgs_types_have_franka_ros2s_fields_and_defaults() -> None:
    from franka_msgs.action import Grasp, Homing, Move
    from franka_msgs.msg import GraspEpsilon

    assert Grasp.Goal.get_fields_and_field_types() == {"width": "double", "epsilon": "franka_msgs/GraspEpsilon",
                                                       "speed": "double", "force": "double"}
    for action in (Grasp, Move, Homing):
        assert action.Result.get_fields_and_field_types() == {"success": "boolean", "error": "string"}
        assert action.Feedback.get_fields_and_field_types() == {"current_width": "double"}
    assert Move.Goal.get_fields_and_field_types() == {"width": "double", "speed": "double"}
    assert Homing.Goal.get_fields_and_field_types() == {}
    assert GraspEpsilon.get_fields_and_field_types() == {"inner": "double", "outer": "double"}
    assert (GraspEpsilon().inner, GraspEpsilon().outer) == (0.005, 0.005)


def test_the_sim_serves_franka_grippers_three_actions_with_their_types(cell: dict) -> None:
    from rclpy.action import get_action_names_and_types

    node = cell["node"]
    found = wait_for(cell["spin"], lambda: (names := dict(get_action_names_and_types(node)))
                     and ACTIONS.keys() <= names.keys() and names, 120.0, "franka_gripper's actions")
    assert {name: found[name] for name in ACTIONS} == {name: [t] for name, t in ACTIONS.items()}


def test_joint_states_come_by_name_with_the_prefix_and_the_fingers(cell: dict) -> None:
    msg = wait_for(cell["spin"], lambda: cell["got"].get("joint_state"), 120.0, "joint_states")
    assert list(msg.name) == [*FR3_ARM, "fr3_finger_joint1", "fr3_finger_joint2"]
    assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 9


def _call(cell: dict, action: type, name: str, goal: object) -> tuple[int, object, list]:
    """(status, result, feedback) of one goal sent by hand over DDS."""
    from rclpy.action import ActionClient

    client = ActionClient(cell["node"], action, name)
    try:
        wait_for(cell["spin"], client.server_is_ready, 120.0, f"the {name} action server")
        feedback: list = []
        sent = client.send_goal_async(goal, feedback_callback=feedback.append)
        handle = wait_for(cell["spin"], lambda: sent.done() and sent.result(), 30.0, f"{name} to accept the goal")
        assert handle.accepted
        result = handle.get_result_async()
        done = wait_for(cell["spin"], lambda: result.done() and result.result(), 30.0, f"{name}'s result")
        wait_for(cell["spin"], lambda: feedback, 10.0, f"{name}'s feedback")
        return done.status, done.result, feedback
    finally:
        client.destroy()


def test_grasp_move_and_homing_by_hand_answer_as_franka_gripper(cell: dict) -> None:
    from action_msgs.msg import GoalStatus

    from franka_msgs.action import Grasp, Homing, Move
    from franka_msgs.msg import GraspEpsilon

    wait_for(cell["spin"], lambda: cell["client"].episodes, 120.0, "the episode")
    status, result, feedback = _call(cell, Homing, "franka_gripper/homing", Homing.Goal())
    assert (status, result.success, result.error) == (GoalStatus.STATUS_SUCCEEDED, True, "")
    assert feedback[-1].feedback.current_width == pytest.approx(0.02)
    # At the ready posture the hand is half a metre above the cloth: the grasp closes on nothing.
    goal = Grasp.Goal(width=0.0, epsilon=GraspEpsilon(), speed=0.1, force=20.0)
    status, result, _ = _call(cell, Grasp, "franka_gripper/grasp", goal)
    assert status == GoalStatus.STATUS_ABORTED and not result.success
    assert result.error.startswith("missed: nearest cloth vertex") and "beyond the grasp radius 30 mm" in result.error
    status, result, _ = _call(cell, Grasp, "franka_gripper/grasp", Grasp.Goal(width=0.2, speed=0.1, force=20.0))
    assert not result.success and result.error == "width 0.2 m outside the hand's [0, 0.08] m"
    status, result, _ = _call(cell, Move, "franka_gripper/move", Move.Goal(width=0.08, speed=0.1))
    assert (status, result.success) == (GoalStatus.STATUS_SUCCEEDED, True)
    status, result, _ = _call(cell, Move, "franka_gripper/move", Move.Goal(width=0.005, speed=0.1))
    assert not result.success and "the simulated hand only opens" in result.error


def test_a_pick_and_place_goal_grasps_and_releases_through_the_actions(cell: dict) -> None:
    from qdp_franka_sim.ros.convert import cloth_cloud_arrays
    from qdp_interfaces.msg import PrimitiveStatus as S
    from qdp_primitives.core.primitives import PrimitiveGoal

    got, client = cell["got"], cell["client"]
    client.wait(lambda: got.get("cloth"), "the cloth", 120.0)
    vertices = cloth_cloud_arrays(got["cloth"])[1]
    pick = vertices[np.argmin(np.linalg.norm(vertices[:, :2] - np.array([0.5, 0.0]), axis=1))].copy()
    pick[2] = float(np.clip(pick[2], 0.0, 0.05))
    goal = PrimitiveGoal("pick_and_place", pick, pick + np.array([0.1, 0.0, 0.0]), lift_height_m=0.1,
                         duration_s=10.0)
    client.send(goal, "pnp-actions")
    done = client.result("pnp-actions", GOAL_TIMEOUT_S)
    assert done.state == S.SUCCEEDED, done.reason
    assert done.grasp_success, "the grasp action closed on the cloth vertex under the pick"


def test_another_joint_prefix_fails_or_rejects_goals_naming_the_missing_joint(cell: dict) -> None:
    """A primitives_node expecting panda_joint* on a cell that publishes fr3_joint*: the running goal FAILS and the
    next is REJECTED, each with one clear reason, and no torque answers those joint states."""
    from sensor_msgs.msg import JointState

    from qdp_common.core.robot import HOME_Q
    from qdp_common.ros import qos
    from qdp_common.ros.joints import joint_state_msg
    from qdp_interfaces.msg import PrimitiveGoal, PrimitiveStatus
    from qdp_interfaces.msg import PrimitiveStatus as S
    from qdp_primitives.core.primitives import PrimitiveGoal as Goal
    from qdp_primitives.ros.convert import goal_msg
    from qdp_primitives.ros.primitives_node import PrimitivesNode

    node, executor, spin = cell["node"], cell["executor"], cell["spin"]
    expecting_panda = PrimitivesNode(context=node.context, namespace="panda_cell")
    executor.add_node(expecting_panda)
    try:
        torques: list = []
        statuses: list = []
        node.create_subscription(JointState, "/panda_cell/control/torque_command", torques.append, qos.CONTROL)
        node.create_subscription(PrimitiveStatus, "/panda_cell/primitive_status", statuses.append, qos.EVENTS)
        state_pub = node.create_publisher(JointState, "/panda_cell/control/joint_state", qos.CONTROL)
        goal_pub = node.create_publisher(PrimitiveGoal, "/panda_cell/primitive_goal", qos.CONTROL)
        fr3_state = wait_for(spin, lambda: cell["got"].get("joint_state"), 60.0, "joint_states")
        wait_for(spin, lambda: state_pub.get_subscription_count() > 0 and goal_pub.get_subscription_count() > 0
                 and expecting_panda.torque_pub.get_subscription_count() > 0, 30.0, "the second node's endpoints")

        def status(goal_id: str, states: tuple[int, ...]) -> object:
            return wait_for(spin, lambda: next((s for s in statuses if s.goal_id == goal_id and s.state in states),
                                               None), 30.0, f"{goal_id}'s status")

        def send(goal_id: str) -> None:
            pick = np.array([0.5, 0.0, 0.0])
            goal = Goal("dynamic", pick, pick + np.array([0.15, 0.0, 0.0]), mid_speed_mps=0.5)
            goal_pub.publish(goal_msg(goal, goal_id, 0))

        home = np.array(HOME_Q)
        state_pub.publish(joint_state_msg(1_000_000, home, np.zeros(7), np.zeros(7)))
        wait_for(spin, lambda: expecting_panda.state is not None, 30.0, "the panda joint state")
        send("then-fr3")
        assert status("then-fr3", (S.ACCEPTED, S.REJECTED)).state == S.ACCEPTED
        state_pub.publish(joint_state_msg(2_000_000, home, np.zeros(7), np.zeros(7)))
        wait_for(spin, lambda: torques, 30.0, "the first torque")
        state_pub.publish(fr3_state)
        failed = status("then-fr3", (S.FAILED, S.SUCCEEDED))
        missing = ("the robot's joint state is unusable: joint state lacks panda_joint1, panda_joint2, panda_joint3, "
                   "panda_joint4, panda_joint5, panda_joint6, panda_joint7: expected the 7 arm joints panda_joint1 .. "
                   "panda_joint7 (robot.joint_prefix 'panda', one of ['panda', 'fr3'])")
        assert failed.state == S.FAILED and missing in failed.reason
        answered = len(torques)
        send("wrong-prefix")
        rejected = status("wrong-prefix", (S.REJECTED, S.ACCEPTED))
        assert rejected.state == S.REJECTED and missing in rejected.reason
        assert len(torques) == answered == 1, "a torque answered a joint state without the arm's joints"
    finally:
        executor.remove_node(expecting_panda)
        expecting_panda.destroy_node()
