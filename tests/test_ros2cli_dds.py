"""qdp's `ros2` over DDS, between its own processes and a real qdp node (recorder_node): topic list / info /
echo / hz / pub, node list, param list / get / set, bag record / info / play with the recorded QoS and /clock,
and the bad inputs of each (one line on stderr, exit code 1, nothing published or recorded)."""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import yaml
from ros2cli_util import PRESENT_DISCOVERY_S, Background, cli_env, ros2

from qdp_bringup.core.bag import _mcap_records

from graph_util import Proc, spec, wait_for

pytestmark = pytest.mark.ros

STATUS = "qdp_interfaces/msg/PrimitiveStatus"
STATUS_YAML = "{goal_id: g7, state: 1, reason: place outside the workspace, header: auto}"


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, object]]:
    """A latched status publisher (`ros2 topic pub`) and a recorder_node (a qdp node with declared parameters)."""
    tmp = tmp_path_factory.mktemp("ros2cli")
    env = cli_env()
    publisher = Background(["topic", "pub", "-r", "10", "-p", "1000", "--qos-durability", "transient_local",
                            "/primitive_status", STATUS, STATUS_YAML], tmp / "pub.log", env)
    recorder = Proc(spec("recorder_node", "qdp_bringup", ["recorder.yaml"], [f"bag_path:={tmp / 'recorder_bag'}"]),
                    tmp, env)
    try:
        publisher.wait_for(lambda t: "publisher: beginning loop" in t, 60.0, "the publisher to start")
        yield {"tmp": tmp, "publisher": publisher, "recorder": recorder}
    finally:
        publisher.stop()
        recorder.stop()


def _until(args: tuple[str, ...], shows: Callable[[str], bool], attempts: int = 3) -> str:
    """The stdout of `ros2 args` once it `shows` what is wanted: each command discovers the graph anew, listing
    verbs for at least 3 s, and a loaded machine can miss a participant in that time."""
    for _attempt in range(attempts):
        result = ros2(*args)
        if result.returncode == 0 and shows(result.stdout):
            break
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_topic_list_info_and_node_list(graph: dict[str, object]) -> None:
    listed = _until(("topic", "list", "-t"), lambda out: f"/primitive_status [{STATUS}]" in out.splitlines())
    assert f"/primitive_status [{STATUS}]" in listed.splitlines(), listed
    info = _until(("topic", "info", "/primitive_status", "-v"),
                  lambda out: "Publisher count: 1\n" in out and "Subscription count: 1\n" in out)
    assert info.startswith(f"Type: {STATUS}\n\nPublisher count: 1\n\n"), info
    assert "Durability: TRANSIENT_LOCAL" in info and "Endpoint type: PUBLISHER" in info
    assert "Subscription count: 1" in info, "recorder_node subscribes to it"
    nodes = _until(("node", "list"), lambda out: "/recorder_node" in out.splitlines())
    assert "/recorder_node" in nodes.splitlines(), nodes


def test_echo_once_with_field_and_no_arr(graph: dict[str, object]) -> None:
    full = ros2("topic", "echo", "/primitive_status", "--once")
    assert full.returncode == 0, full.stderr
    doc = yaml.safe_load(full.stdout.split("---")[0])
    assert full.stdout.endswith("---\n") and list(doc)[:4] == ["header", "goal_id", "state", "reason"]
    assert doc["goal_id"] == "g7" and doc["reason"] == "place outside the workspace"
    assert doc["header"]["stamp"]["sec"] > 0, "header: auto stamps it"
    field = ros2("topic", "echo", "/primitive_status", STATUS, "--once", "--field", "reason")
    assert field.stdout == "place outside the workspace\n---\n"


def test_hz_prints_the_rate(graph: dict[str, object]) -> None:
    hz = Background(["topic", "hz", "/primitive_status"], Path(graph["tmp"]) / "hz.log")
    try:
        text = hz.wait_for(lambda t: "window:" in t, 60.0, "a rate")
    finally:
        assert hz.stop() == 0
    rate = float(text.split("average rate: ")[1].split()[0])
    assert 2.0 < rate < 30.0, text  # published at 10 Hz; loose, for a loaded machine


ABSENT_S = "3"  # what is not there after 3 s of discovery is not going to be
PRESENT_S = PRESENT_DISCOVERY_S  # what is there is found as soon as discovery sees it


@pytest.mark.parametrize(("args", "discovery_s", "message"), [
    (("topic", "echo", "/no_such_topic", "--once"), ABSENT_S, "Unknown topic '/no_such_topic'"),
    (("topic", "echo", "/primitive_status", "--once", "--field", "header.nope"), PRESENT_S,
     "Invalid field 'header.nope'"),
    (("topic", "info", "/no_such_topic"), ABSENT_S, "Unknown topic '/no_such_topic'"),
    (("param", "list", "/no_such_node"), ABSENT_S, "Node not found: '/no_such_node'"),
    (("param", "get", "/recorder_node", "no_such_param"), PRESENT_S, "Parameter not set: 'no_such_param'"),
    (("topic", "pub", "--once", "--max-wait-time-secs", "3", "/nobody_listens", STATUS, "{}"), ABSENT_S,
     "Timed out after 3 s"),
    (("action", "send_goal", "--timeout", "2", "/no_server", "qdp_interfaces/action/ExecutePrimitive", "{}"),
     ABSENT_S, "Action server '/no_server' is not available"),
    (("service", "call", "--timeout", "2", "/no_service", "qdp_interfaces/srv/ResetEpisode", "{seed: 1}"),
     ABSENT_S, "Service '/no_service' is not available"),
])
def test_bad_graph_input_is_one_line_and_exit_code_1(graph: dict[str, object], args: tuple[str, ...],
                                                     discovery_s: str, message: str) -> None:
    env = cli_env()
    env["QDP_ROS2CLI_DISCOVERY_S"] = discovery_s
    result = ros2(*args, env=env)
    assert result.returncode == 1, result
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr


@pytest.mark.parametrize(("values", "message"), [
    ("{state: 300}", "out of range [0, 255]"),
    ("{goal: x}", "has no field 'goal'"),
    ("{state: [1}", "is not valid YAML"),
    ("{progress: fast}", "'fast' is a str, expected a number"),
])
def test_pub_with_bad_values_publishes_nothing(graph: dict[str, object], values: str, message: str) -> None:
    result = ros2("topic", "pub", "--once", "/primitive_status", STATUS, values)
    assert result.returncode == 1 and message in result.stderr and result.stdout == "", "fails before publishing"


@pytest.mark.parametrize(("args", "message"), [
    (("action", "send_goal", "/execute_primitive", "qdp_interfaces/action/Nope", "{}"),
     "'qdp_interfaces/action' has no 'Nope' (known: ExecutePrimitive)"),
    (("action", "send_goal", "/execute_primitive", "qdp_interfaces/action/ExecutePrimitive", "{goal: {pick: 1}}"),
     "has no field 'goal.pick'"),
    (("action", "send_goal", "/execute_primitive", "qdp_interfaces/action/ExecutePrimitive", "{goal: {goal_id: [}"),
     "is not valid YAML"),
    (("service", "call", "/reset_episode", "qdp_interfaces/srv/ResetEpisode", "{seed: -1}"),
     "Field 'seed' (uint32): -1 is out of range"),
    (("service", "call", "/reset_episode", "qdp_interfaces/srv/Nope"), "'qdp_interfaces/srv' has no 'Nope'"),
    (("param", "set", "/recorder_node", "drain_s", ""), "Parameter value '' is empty"),
    (("topic", "echo", "/primitive_status", STATUS, "--once", "--field", "header.nope"), "Invalid field 'header.nope'"),
])
def test_bad_call_input_fails_before_dds(args: tuple[str, ...], message: str) -> None:
    result = ros2(*args)
    assert result.returncode == 1 and result.stdout == "", result
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_param_list_get_set(graph: dict[str, object]) -> None:
    names = ros2("param", "list", "/recorder_node").stdout.splitlines()
    assert "  image_stride" in names and "  use_sim_time" in names and names == sorted(names)
    assert ros2("param", "get", "/recorder_node", "storage").stdout == "String value is: mcap\n"
    result = ros2("param", "set", "/recorder_node", "image_period_s", "3.5")
    assert result.returncode == 0 and result.stdout == "Set parameter successful\n", result.stderr
    assert ros2("param", "get", "/recorder_node", "image_period_s").stdout == "Double value is: 3.5\n"
    refused = ros2("param", "set", "/recorder_node", "image_stride", "99")  # as ros2cli: on stderr, exit code 0
    assert (refused.returncode, refused.stdout) == (0, "") and refused.stderr.startswith("Setting parameter failed: ")


def _rows(db: Path) -> int:
    """Messages committed to a rosbag2 sqlite3 file so far (the recorder commits every second)."""
    if not db.is_file():
        return 0
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        return conn.execute("SELECT count(*) FROM messages").fetchone()[0]
    except sqlite3.OperationalError:  # the table is not there yet
        return 0
    finally:
        conn.close()


def test_bag_record_all_with_sim_time(graph: dict[str, object]) -> None:
    tmp = Path(graph["tmp"])
    bag = tmp / "all_bag"
    recorder = Background(["bag", "record", "-a", "-o", str(bag), "--use-sim-time"], tmp / "all.log")
    try:
        recorder.wait_for(lambda t: "Subscribed to topic '/primitive_status'" in t, 60.0, "the subscription")
        # a status in the file's checkpointed chunks (the subscription may match the publisher a while after it
        # was created; the file's size alone also grows with /rosout)
        mcap = bag / "all_bag.mcap"
        wait_for(lambda: time.sleep(0.2), lambda: mcap.is_file() and any(
            topic == "/primitive_status" for topic, *_ in _mcap_records(mcap)), 60.0, "a status on disk")
    finally:
        assert recorder.stop() == 0, recorder.output()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts["/primitive_status"] >= 1 and "/rosout" in counts
    assert not any(name.split("/")[-1].startswith("_") for name in counts), "hidden topics are left out"
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 0, "sim time, and nothing publishes /clock"


def test_bag_record_info_play_keeps_qos_and_clock(graph: dict[str, object]) -> None:
    tmp = Path(graph["tmp"])
    bag = tmp / "cli_bag"
    recorder = Background(["bag", "record", "/primitive_status", "-o", str(bag), "-s", "sqlite3"], tmp / "rec.log")
    try:
        recorder.wait_for(lambda t: "Subscribed to topic '/primitive_status'" in t, 60.0, "the subscription")
        wait_for(lambda: None, lambda: _rows(bag / "cli_bag.db3") >= 5, 60.0, "five statuses in the bag")
    finally:
        assert recorder.stop() == 0, recorder.output()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["ros_distro"] == "jazzy" and meta["storage_identifier"] == "sqlite3"
    (topic,) = meta["topics_with_message_count"]
    assert topic["message_count"] >= 5 and topic["topic_metadata"]["offered_qos_profiles"][0]["durability"] == \
        "transient_local"
    info = ros2("bag", "info", str(bag)).stdout
    assert f"Topic: /primitive_status | Type: {STATUS} | Count: {topic['message_count']} |" in info

    graph["publisher"].stop()  # from here on, only the player publishes statuses
    # A transient-local subscriber matches only a transient-local publisher: receiving proves the QoS was kept.
    listener = Background(["topic", "echo", "/primitive_status", STATUS, "--field", "goal_id", "--qos-durability",
                           "transient_local"], tmp / "listen.log")
    clock = Background(["topic", "echo", "/clock", "rosgraph_msgs/msg/Clock", "--once"], tmp / "clock.log")
    try:
        # -d 8: the two echo processes just started discover the player during its delay (discovery can take more
        # than 3 s on a loaded machine, and /clock is only published while playing)
        played = ros2("bag", "play", str(bag), "--clock", "50", "-d", "8", "-r", "4")
        assert played.returncode == 0 and f"Played {topic['message_count']} messages of 1 topics" in played.stdout, \
            played
        # all of them, or the 10 the player's transient-local history (the recorded depth) keeps for a late match
        listener.wait_for(lambda t: t.count("g7") >= min(topic["message_count"], 10), 30.0, "the recorded statuses")
        clock.wait_for(lambda t: "clock:" in t, 30.0, "a /clock message")
    finally:
        listener.stop()
        clock.stop()


def test_bag_record_bad_input_records_nothing(graph: dict[str, object]) -> None:
    tmp = Path(graph["tmp"])
    exists = tmp / "exists"
    exists.mkdir()
    result = ros2("bag", "record", "-a", "-o", str(exists))
    assert result.returncode == 1 and result.stderr.strip() == f"Output folder '{exists}' already exists."
    assert list(exists.iterdir()) == []
    neither = ros2("bag", "record", "-o", str(tmp / "never"))
    assert neither.returncode == 1 and "Give either -a / --all or the topics" in neither.stderr
    assert not (tmp / "never").exists()
    bag = tmp / "cli_bag"  # recorded by the test before
    unknown = ros2("bag", "play", str(bag), "--topics", "/nope")
    assert unknown.returncode == 1 and "Topics ['/nope'] are not in the bag (its topics: /primitive_status)" in \
        unknown.stderr
