"""docs/architecture.md's "Running on a real cell" table, checked on the running graph in each controller mode: the
robot's process (arm_container), camera_node, coverage_node and, in external mode, primitives_node in its own
process. Every row's name, type and endpoint is looked up on the graph and its messages read: the Cartesian target,
the arm's state, the gripper's actions, colour, depth and the camera model, and where coverage comes from (the
camera's, coverage_node's `perception/coverage`; sim_node's episode in the sim only)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from qdp_primitives.ros.goal_client import GoalClient

from graph_util import Proc, arm_container, graph_env, raise_if_dead, spec, wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow]

START_S = 180.0
TARGET = "/cartesian_impedance_example_controller/equilibrium_pose"
ACTIONS = {"/franka_gripper/grasp": "franka_msgs/action/Grasp", "/franka_gripper/move": "franka_msgs/action/Move",
           "/franka_gripper/homing": "franka_msgs/action/Homing"}
TOPICS = {"/joint_states": "sensor_msgs/msg/JointState", "/rgb/image_raw": "sensor_msgs/msg/Image",
          "/rgb/camera_info": "sensor_msgs/msg/CameraInfo", "/depth_to_rgb/image_raw": "sensor_msgs/msg/Image",
          "/depth_to_rgb/camera_info": "sensor_msgs/msg/CameraInfo",
          "/primitive_goal": "qdp_interfaces/msg/PrimitiveGoal",
          "/primitive_status": "qdp_interfaces/msg/PrimitiveStatus",
          "/episode": "qdp_interfaces/msg/EpisodeState", "/perception/coverage": "qdp_interfaces/msg/ClothCoverage"}
"""The topics both modes carry (the table's rows, and qdp's own goal and status topics)."""


@pytest.fixture(scope="module", params=["internal", "external"])
def cell(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    from sensor_msgs.msg import CameraInfo, Image, JointState

    from qdp_bringup.core.launch import arm_container_spec
    from qdp_common.paths import config_dir
    from qdp_common.ros import qos
    from qdp_interfaces.msg import ClothCoverage

    mode = request.param
    tmp = tmp_path_factory.mktemp(f"real_cell_{mode}")
    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    sim = ("physics.grid_per_edge:=8", "seed:=3")
    cfg = config_dir()
    procs = [Proc(arm_container_spec((cfg / "sim.yaml", cfg / "bringup.yaml"), sim, controller="external"), tmp, env),
             Proc(spec("primitives_node", "qdp_primitives", ["primitives.yaml", "bringup.yaml"],
                       ["controller:=external"]), tmp, env)] if mode == "external" else [arm_container(tmp, env, sim)]
    procs.append(Proc(spec("camera_node", "qdp_perception", ["camera.yaml"], ["image_scale:=0.25", "rate_hz:=5.0"]),
                      tmp, env))
    procs.append(Proc(spec("coverage_node", "qdp_perception", ["coverage.yaml"]), tmp, env))
    try:
        with GoalClient(f"real_cell_{mode}_client", lambda: raise_if_dead(*procs)) as client:
            got: dict = {}
            keep = lambda key: lambda m: got.__setitem__(key, m)
            node = client.node
            node.create_subscription(JointState, "joint_states", keep("joints"), qos.SENSOR)
            node.create_subscription(Image, "rgb/image_raw", keep("rgb"), qos.SENSOR)
            node.create_subscription(Image, "depth_to_rgb/image_raw", keep("depth"), qos.SENSOR)
            node.create_subscription(CameraInfo, "rgb/camera_info", keep("info"), qos.SENSOR)
            node.create_subscription(ClothCoverage, "perception/coverage", keep("coverage"), qos.EVENTS)
            client.wait(lambda: {"joints", "rgb", "depth", "info", "coverage"} <= got.keys() and client.episodes
                        and client.pub.get_subscription_count() > 0, "the cell's first messages", START_S)
            yield {"mode": mode, "client": client, "node": node, "got": got}
    finally:
        for proc in procs:
            proc.stop()


def _endpoints(node, topic: str, publishers: bool) -> dict[str, str]:
    infos = node.get_publishers_info_by_topic(topic) if publishers else node.get_subscriptions_info_by_topic(topic)
    return {info.node_name: info.topic_type for info in infos}


def test_every_interface_of_the_table_has_its_name_type_and_endpoints(cell: dict) -> None:
    from rclpy.action import get_action_names_and_types

    node, mode = cell["node"], cell["mode"]
    topics = wait_for(cell["client"].spin, lambda: (t := dict(node.get_topic_names_and_types()))
                      and TOPICS.keys() <= t.keys() and t, 60.0, "the table's topics")
    assert {name: topics[name] for name in TOPICS} == {name: [t] for name, t in TOPICS.items()}
    actions = wait_for(cell["client"].spin, lambda: (a := dict(get_action_names_and_types(node)))
                       and ACTIONS.keys() <= a.keys() and a, 60.0, "franka_gripper's actions")
    assert {name: actions[name] for name in ACTIONS} == {name: [t] for name, t in ACTIONS.items()}
    # the Cartesian target: primitives_node -> the robot's controller, external mode only
    if mode == "external":
        assert _endpoints(node, TARGET, True) == {"primitives_node": "geometry_msgs/msg/PoseStamped"}
        assert _endpoints(node, TARGET, False)["cartesian_impedance_example_controller"] == \
            "geometry_msgs/msg/PoseStamped"
        assert "primitives_node" in _endpoints(node, "/joint_states", False)  # it monitors the arm from them
    else:
        assert TARGET not in topics
    # joint torques never cross DDS: the 1 kHz lockstep is in arm_container's memory in both modes
    assert "/control/torque_command" not in topics and "/control/joint_state" not in topics
    assert _endpoints(node, "/joint_states", True) == {"sim_node": "sensor_msgs/msg/JointState"}
    for name in ("/rgb/image_raw", "/depth_to_rgb/image_raw", "/rgb/camera_info"):
        assert _endpoints(node, name, True) == {"camera_node": topics[name][0]}
    assert _endpoints(node, "/episode", True) == {"sim_node": "qdp_interfaces/msg/EpisodeState"}  # sim only
    assert _endpoints(node, "/perception/coverage", True) == {"coverage_node": "qdp_interfaces/msg/ClothCoverage"}
    for name in ("/rgb/image_raw", "/depth_to_rgb/image_raw", "/rgb/camera_info", "/joint_states"):
        assert "coverage_node" in _endpoints(node, name, False)


def test_the_tables_messages_are_the_real_drivers(cell: dict) -> None:
    got = cell["got"]
    joints = got["joints"]
    assert list(joints.name) == [*(f"panda_joint{i}" for i in range(1, 8)), "panda_finger_joint1",
                                 "panda_finger_joint2"]
    assert got["rgb"].encoding == "bgra8"
    depth = got["depth"]
    assert depth.encoding == "16UC1" and depth.header.frame_id == got["rgb"].header.frame_id
    assert (depth.width, depth.height) == (got["rgb"].width, got["rgb"].height)
    info = got["info"]
    assert info.distortion_model == "rational_polynomial" and len(info.d) == 8 and any(info.d)
    coverage = got["coverage"]  # the camera's, stamped with its image's stamp, over the episode's flat cloth
    assert 0.0 < coverage.coverage <= 1.05 and coverage.header.frame_id == got["rgb"].header.frame_id
    assert coverage.flat_area_m2 == pytest.approx(cell["client"].episodes[-1].cloth_width_m
                                                  * cell["client"].episodes[-1].cloth_length_m)
    # each frame carries its own device stamp: colour and depth are never stamped alike
    cell["client"].wait(lambda: got["rgb"].header.stamp != got["depth"].header.stamp or None, "a colour-depth pair",
                        30.0)

def test_the_camera_pose_and_model_come_from_one_calibration_file() -> None:
    """The sim's camera renders with config/camera_calibration.yaml's model; on a real cell the same file's
    T_base_camera is the hand-eye calibration, and the intrinsics come from the driver's camera_info."""
    from qdp_common.core.camera import load_camera_calibration

    calibration = load_camera_calibration(Path(__file__).resolve().parents[1] / "config" / "camera_calibration.yaml")
    assert calibration.distortion_model == "rational_polynomial" and len(calibration.distortion) == 8
    assert calibration.T_base_camera.matrix().shape == (4, 4) and any(calibration.distortion)
