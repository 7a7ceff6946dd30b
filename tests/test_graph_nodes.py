"""The node graph as real processes over DDS: topics come up, bad goals are rejected with their reason and
nothing moves, a goal runs to SUCCEEDED (a second one meanwhile is rejected as busy), the bag holds it, a
killed recorder's bag is repaired, a killed sim fails the running goal while primitives_node lives on."""

from __future__ import annotations

import math
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from qdp_primitives.ros.goal_client import GoalClient

from graph_util import Proc, graph_env, raise_if_dead, spec

pytestmark = [pytest.mark.ros, pytest.mark.slow]

GRID = 8
GOAL_TIMEOUT_S = 300.0


class Graph:
    """The processes and a client node in this test process."""

    def __init__(self, tmp: Path) -> None:
        import os

        self.env = graph_env()
        os.environ["ROS_DOMAIN_ID"] = self.env["ROS_DOMAIN_ID"]
        self.tmp = tmp
        self.bag = tmp / "bag"
        self.procs = {
            "sim_node": Proc(spec("sim_node", "qdp_franka_sim", ["sim.yaml", "bringup.yaml"],
                                  [f"physics.grid_per_edge:={GRID}", "seed:=3"]), tmp, self.env),
            "primitives_node": Proc(spec("primitives_node", "qdp_primitives", ["primitives.yaml", "bringup.yaml"]),
                                    tmp, self.env),
            "camera_node": Proc(spec("camera_node", "qdp_perception", ["camera.yaml"],
                                     ["image_scale:=0.25", "rate_hz:=5.0"]), tmp, self.env),
            "recorder_node": Proc(spec("recorder_node", "qdp_bringup", ["recorder.yaml"],
                                       [f"bag_path:={self.bag}", "image_period_s:=0.0",
                                        "drain_s:=2.0"]), tmp, self.env),  # margin on a loaded CI machine
        }
        from sensor_msgs.msg import CameraInfo, Image, JointState

        from qdp_common.ros import qos
        from qdp_interfaces.msg import EpisodeState

        # sim_node is killed on purpose by a test: primitives_node must outlive it
        self.client = GoalClient("graph_test_client", lambda: raise_if_dead(
            *(proc for name, proc in self.procs.items() if name != "sim_node")))
        self.node = self.client.node
        self.joint_states: list[JointState] = []
        self.latest: dict[str, Any] = {}
        self.node.create_subscription(JointState, "joint_states", self._on_js, qos.SENSOR)
        self.node.create_subscription(EpisodeState, "episode", lambda m: self.latest.__setitem__("episode", m),
                                      qos.LATCHED)
        for topic, cls in (("rgb/image_raw", Image), ("depth_to_rgb/image_raw", Image),
                           ("rgb/camera_info", CameraInfo)):
            self.node.create_subscription(cls, topic, lambda m, t=topic: self.latest.__setitem__(t, m), qos.SENSOR)

    def _on_js(self, msg: Any) -> None:
        self.joint_states.append(msg)
        del self.joint_states[:-200]

    def wait(self, cond: Any, what: str, timeout_s: float = 60.0) -> Any:
        return self.client.wait(cond, what, timeout_s)

    def status_of(self, goal_id: str, states: tuple[int, ...]) -> Any:
        return self.client.status(goal_id, states)

    def send(self, goal_id: str, primitive: str, pick: np.ndarray, place: np.ndarray, **params: float) -> None:
        """Publish a goal once its readers are matched: primitives_node, and the recorder while it runs.

        Counted from the processes, not fixed: once a test has stopped the recorder, waiting for it would pass only
        while a killed recorder's subscription outlived it (until its DDS lease ran out), which fails on slow
        machines."""
        from qdp_primitives.core.primitives import PrimitiveGoal

        goal = PrimitiveGoal(primitive, np.asarray(pick, float), np.asarray(place, float), **params)
        readers = [name for name in ("primitives_node", "recorder_node") if not self.procs[name].stopped]
        self.client.send(goal, goal_id, len(readers))

    def close(self) -> None:
        self.client.close()
        for proc in self.procs.values():
            proc.stop()


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Graph]:
    g = Graph(tmp_path_factory.mktemp("graph"))
    try:
        yield g
    finally:
        g.close()


def _tcp(graph: Graph) -> np.ndarray:
    from qdp_common.ros.joints import joint_positions
    from qdp_primitives.core.impedance import CartesianImpedanceController

    return CartesianImpedanceController().tcp_pose(joint_positions(graph.joint_states[-1]))[0]


def test_topics_come_up_with_the_kinect_drivers_names_and_encodings(graph: Graph) -> None:
    from qdp_common.ros.convert import ns_from_time

    graph.wait(lambda: graph.joint_states and "episode" in graph.latest, "joint states and the episode", 120.0)
    graph.wait(lambda: all(t in graph.latest for t in ("rgb/image_raw", "depth_to_rgb/image_raw", "rgb/camera_info")),
               "camera images", 60.0)
    rgb, depth, info = (graph.latest[t] for t in ("rgb/image_raw", "depth_to_rgb/image_raw", "rgb/camera_info"))
    assert (rgb.encoding, depth.encoding) == ("bgra8", "16UC1")  # the driver's default depth_unit
    assert (rgb.width, rgb.height, info.width, info.height) == (320, 180, 320, 180)
    assert rgb.header.frame_id == depth.header.frame_id == "rgb_camera_link"
    assert info.distortion_model == "rational_polynomial" and len(info.d) == 8 and any(info.d)
    assert np.all(np.frombuffer(depth.data, np.uint16) > 0)  # the table fills the view: every pixel has a reading
    graph.wait(lambda: ns_from_time(graph.latest["depth_to_rgb/image_raw"].header.stamp)  # stamped by its own stream
               - ns_from_time(graph.latest["rgb/image_raw"].header.stamp) == 4_000_000, "a colour/depth pair", 30.0)
    assert 0.0 < graph.latest["episode"].coverage <= 1.05


@pytest.mark.parametrize("goal_id, primitive, pick, expected", [
    ("bad-kind", "fold", (0.5, 0.0, 0.0), "unknown primitive 'fold'"),
    ("bad-place", "pick_and_place", (0.5, 0.0, 0.0), "place_m [0.9, 0.0, 0.0] rejected: x = 0.900 m outside"),
    ("bad-nan", "pick_and_place", (math.nan, 0.0, 0.0), "pick_m"),
])
def test_bad_goal_is_rejected_with_its_reason_and_nothing_moves(graph: Graph, goal_id: str, primitive: str,
                                                                pick: tuple, expected: str) -> None:
    from qdp_common.ros.convert import ns_from_time
    from qdp_interfaces.msg import PrimitiveStatus as S

    graph.wait(lambda: graph.joint_states, "joint states")
    before = _tcp(graph)
    place = (0.9, 0.0, 0.0) if goal_id == "bad-place" else (0.5, 0.1, 0.0)
    graph.send(goal_id, primitive, np.array(pick), np.array(place), lift_height_m=0.1, duration_s=10.0)
    status = graph.wait(lambda: graph.status_of(goal_id, (S.REJECTED, S.ACCEPTED, S.RUNNING)), f"status of {goal_id}")
    assert status.state == S.REJECTED and expected in status.reason
    t_reject = ns_from_time(graph.joint_states[-1].header.stamp)
    graph.wait(lambda: ns_from_time(graph.joint_states[-1].header.stamp) > t_reject + 300_000_000,
               "0.3 s of sim time after the rejection")
    assert np.linalg.norm(_tcp(graph) - before) < 1e-3, "the arm moved after a rejected goal"
    assert not graph.status_of(goal_id, (S.ACCEPTED, S.RUNNING))


def _cloth_goal(graph: Graph) -> tuple[np.ndarray, np.ndarray]:
    """A pick on the cloth inside the workspace and a place 0.2 m from it towards the workspace centre."""
    from qdp_common.workspace import Workspace

    ws = Workspace()
    state = graph.wait(lambda: graph.latest.get("episode"), "the episode", 120.0)
    assert state.episode_id
    pick = np.array([0.5, 0.0, 0.0])
    place = pick + np.array([0.15, 0.0, 0.0])
    assert ws.contains(pick) and ws.contains(place)
    return pick, place


def test_goal_runs_to_success_and_a_second_one_meanwhile_is_busy(graph: Graph) -> None:
    from qdp_interfaces.msg import PrimitiveStatus as S

    pick, place = _cloth_goal(graph)
    graph.send("run-1", "dynamic", pick, place, mid_speed_mps=0.5)
    graph.wait(lambda: graph.status_of("run-1", (S.RUNNING,)), "run-1 RUNNING")
    graph.send("run-2", "dynamic", pick, place, mid_speed_mps=0.5)
    busy = graph.wait(lambda: graph.status_of("run-2", (S.REJECTED, S.ACCEPTED)), "an answer to run-2")
    assert busy.state == S.REJECTED and busy.reason.startswith("busy: executing goal run-1")
    done = graph.wait(lambda: graph.status_of("run-1", (S.SUCCEEDED, S.FAILED)), "run-1 to end", GOAL_TIMEOUT_S)
    assert done.state == S.SUCCEEDED, done.reason
    assert done.progress == pytest.approx(1.0) and 0 < done.coverage_after <= 1.05
    assert done.tracking_max_m < 0.02


def test_bag_holds_the_goal_statuses_and_images(graph: Graph) -> None:
    from qdp_bringup.core.bag import open_reader

    assert graph.procs["recorder_node"].stop(signal.SIGINT) == 0, graph.procs["recorder_node"].output()[-2000:]
    with open_reader([graph.bag]) as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
        goals = [reader.deserialize(raw, c.msgtype).goal_id for c, _t, raw in
                 reader.messages([c for c in reader.connections if c.topic == "/primitive_goal"])]
        final = [reader.deserialize(raw, c.msgtype) for c, _t, raw in
                 reader.messages([c for c in reader.connections if c.topic == "/primitive_status"])]
    assert "run-1" in goals and "bad-kind" in goals
    assert any(s.goal_id == "run-1" and s.state == 3 for s in final)
    assert topics["/rgb/image_raw"] > 0 and topics["/depth_to_rgb/image_raw"] > 0 and topics["/joint_states"] > 100


def test_sigkilled_recorder_leaves_a_bag_that_repairs(graph: Graph) -> None:
    from qdp_bringup.core.bag import is_complete, open_reader, repair

    bag = graph.tmp / "killed_bag"
    proc = Proc(spec("recorder_node", "qdp_bringup", ["recorder.yaml"],
                     [f"bag_path:={bag}", "checkpoint_period_s:=0.2"]), graph.tmp, graph.env)
    try:
        graph.wait(lambda: (bag / "killed_bag.mcap").is_file() and (bag / "killed_bag.mcap").stat().st_size > 300_000,
                   "the recorder to write", 60.0)
    finally:
        proc.stop(signal.SIGKILL)
    assert not is_complete(bag)
    assert repair(bag).messages > 0
    with open_reader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts.get("/joint_states", 0) > 0 and counts.get("/rgb/image_raw", 0) > 0, counts


def test_action_goal_gives_feedback_and_cancels(graph: Graph) -> None:
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from qdp_interfaces.action import ExecutePrimitive
    from qdp_primitives.core.primitives import PrimitiveGoal
    from qdp_primitives.ros.convert import goal_msg

    pick, place = _cloth_goal(graph)
    client = ActionClient(graph.node, ExecutePrimitive, "execute_primitive")
    graph.wait(lambda: client.server_is_ready(), "the execute_primitive action server")
    feedback: list = []
    goal = goal_msg(PrimitiveGoal("pick_and_place", pick, place, lift_height_m=0.1, duration_s=10.0), "act-1", 0)
    sent = client.send_goal_async(ExecutePrimitive.Goal(goal=goal), feedback_callback=feedback.append)
    handle = graph.wait(lambda: sent.done() and sent.result(), "the goal to be accepted")
    assert handle.accepted
    graph.wait(lambda: any(f.feedback.progress > 0.02 for f in feedback), "feedback with progress", 120.0)
    assert feedback[-1].feedback.phase in ("approach", "descend", "lift", "carry")
    handle.cancel_goal_async()
    result = handle.get_result_async()
    done = graph.wait(lambda: result.done() and result.result(), "the cancelled goal's result", 60.0)
    assert done.status == GoalStatus.STATUS_CANCELED
    assert done.result.status.state == 4 and "cancelled by the action client" in done.result.status.reason
    client.destroy()


def test_reset_episode_service_starts_a_new_seeded_cloth(graph: Graph) -> None:
    from qdp_interfaces.srv import ResetEpisode

    before = graph.wait(lambda: graph.latest.get("episode"), "the episode").episode_id
    client = graph.node.create_client(ResetEpisode, "reset_episode")
    graph.wait(lambda: client.service_is_ready(), "the reset_episode service")
    future = client.call_async(ResetEpisode.Request(seed=7))
    response = graph.wait(lambda: future.done() and future.result(), "the reset", 120.0)
    assert response.success and response.episode_id.startswith("s7-") and response.episode_id != before
    assert 0.0 < response.coverage <= 1.05
    graph.wait(lambda: graph.latest["episode"].episode_id == response.episode_id, "the new episode's state")
    graph.node.destroy_client(client)


def test_sim_killed_mid_primitive_fails_the_goal_and_primitives_node_lives_on(graph: Graph) -> None:
    from qdp_interfaces.msg import PrimitiveStatus as S

    pick, place = _cloth_goal(graph)
    graph.send("doomed", "pick_and_place", pick, place, lift_height_m=0.1, duration_s=10.0)
    graph.wait(lambda: (s := graph.status_of("doomed", (S.RUNNING,))) and s.progress > 0.02, "doomed under way", 120.0)
    graph.procs["sim_node"].stop(signal.SIGKILL)
    failed = graph.wait(lambda: graph.status_of("doomed", (S.FAILED, S.SUCCEEDED)), "doomed to fail", 30.0)
    assert failed.state == S.FAILED and "no joint state from the robot" in failed.reason
    assert graph.procs["primitives_node"].alive()
    graph.send("after", "dynamic", pick, place, mid_speed_mps=0.5)
    answer = graph.wait(lambda: graph.status_of("after", (S.ACCEPTED, S.REJECTED)), "primitives_node to answer", 30.0)
    assert answer is not None
