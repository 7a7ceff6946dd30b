"""qdp_interfaces: the message contract, its comments, and a CDR round trip through rclpy; qdp's copy of franka_msgs:
the listed files, and the wire identity of franka_ros2's types."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
IFACE_DIR = REPO / "src" / "qdp_interfaces"

GOAL_FIELDS = {
    "header": "std_msgs/Header",
    "goal_id": "string",
    "primitive": "string",
    "pick_world": "geometry_msgs/Point",
    "place_world": "geometry_msgs/Point",
    "pick_u": "int32",
    "pick_v": "int32",
    "place_u": "int32",
    "place_v": "int32",
    "lift_height_m": "double",
    "duration_s": "double",
    "mid_speed_mps": "double",
    "image_stamp": "builtin_interfaces/Time",
}
STATUS_FIELDS = {
    "header": "std_msgs/Header",
    "goal_id": "string",
    "state": "uint8",
    "reason": "string",
    "progress": "float",
    "coverage_before": "double",
    "coverage_after": "double",
    "tracking_rms_m": "double",
    "tracking_max_m": "double",
    "grasp_success": "boolean",
}


@pytest.mark.parametrize(
    "path", sorted([*IFACE_DIR.glob("msg/*.msg"), *IFACE_DIR.glob("action/*.action")]), ids=lambda p: p.name
)
def test_every_field_and_constant_has_a_comment(path: Path) -> None:
    previous = ""
    undocumented = []
    for line in path.read_text().splitlines():
        stripped = line.strip()
        is_definition = stripped and not stripped.startswith("#") and stripped != "---"
        if is_definition and "#" not in stripped and not previous.startswith("#"):
            undocumented.append(stripped)
        previous = stripped
    assert not undocumented, f"{path.name}: definitions without a comment (above or inline): {undocumented}"


@pytest.mark.ros
def test_message_fields_match_the_contract() -> None:
    from qdp_interfaces.msg import PrimitiveGoal, PrimitiveStatus

    assert PrimitiveGoal.get_fields_and_field_types() == GOAL_FIELDS
    assert PrimitiveStatus.get_fields_and_field_types() == STATUS_FIELDS
    states = {n: getattr(PrimitiveStatus, n) for n in ("ACCEPTED", "REJECTED", "RUNNING", "SUCCEEDED", "FAILED")}
    assert states == {"ACCEPTED": 0, "REJECTED": 1, "RUNNING": 2, "SUCCEEDED": 3, "FAILED": 4}


def _goal():  # -> PrimitiveGoal
    from qdp_interfaces.msg import PrimitiveGoal

    goal = PrimitiveGoal(goal_id="g-1", primitive="pick_and_place", pick_u=12, pick_v=-1, place_u=64, place_v=70)
    goal.header.frame_id = "world"
    goal.header.stamp.sec, goal.header.stamp.nanosec = 5, 250
    goal.pick_world.x, goal.pick_world.y, goal.pick_world.z = 0.4, -0.1, 0.02
    goal.place_world.x, goal.place_world.y, goal.place_world.z = 0.55, 0.2, 0.0
    goal.lift_height_m, goal.duration_s = 0.1, 2.0
    goal.image_stamp.sec = 4
    return goal


@pytest.mark.ros
def test_messages_round_trip_through_cdr() -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    from qdp_interfaces.msg import PrimitiveGoal, PrimitiveStatus

    goal = _goal()
    status = PrimitiveStatus(goal_id="g-1", state=PrimitiveStatus.SUCCEEDED, reason="", progress=1.0)
    status.coverage_before, status.coverage_after = 0.47, 0.84
    status.tracking_rms_m, status.tracking_max_m, status.grasp_success = 0.0012, 0.004, True
    for msg, cls in ((goal, PrimitiveGoal), (status, PrimitiveStatus)):
        data = serialize_message(msg)
        assert isinstance(data, bytes) and data
        assert deserialize_message(data, cls) == msg
    assert deserialize_message(serialize_message(goal), PrimitiveGoal).pick_world.y == pytest.approx(-0.1)


@pytest.mark.ros
def test_action_parts_have_the_contract_types_and_round_trip() -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    from qdp_interfaces.action import ExecutePrimitive
    from qdp_interfaces.msg import PrimitiveGoal, PrimitiveStatus

    goal = ExecutePrimitive.Goal(goal=_goal())
    result = ExecutePrimitive.Result(status=PrimitiveStatus(goal_id="g-1", state=PrimitiveStatus.FAILED, reason="x"))
    feedback = ExecutePrimitive.Feedback(progress=0.5, phase="transport")
    assert isinstance(goal.goal, PrimitiveGoal)
    assert ExecutePrimitive.Feedback.get_fields_and_field_types() == {"progress": "float", "phase": "string"}
    for msg in (goal, result, feedback):
        assert deserialize_message(serialize_message(msg), type(msg)) == msg


@pytest.mark.parametrize("package", ["qdp_interfaces", "franka_msgs"])
def test_interface_files_are_listed_in_cmake(package: str) -> None:
    folder = REPO / "src" / package
    cmake = (folder / "CMakeLists.txt").read_text()
    listed = set(re.findall(r'"((?:msg|srv|action)/\w+\.(?:msg|srv|action))"', cmake))
    on_disk = {p.relative_to(folder).as_posix() for p in folder.glob("*/*")
               if p.suffix in {".msg", ".srv", ".action"}}
    assert listed == on_disk


FRANKA_GRASP_EPSILON_HASH = "RIHS01_387fda91ae7324c144958fa617e7d5dc21f99d6b054b141b073ead3d082f46d3"
"""franka_msgs/msg/GraspEpsilon's type hash as rosidl generates it from franka_ros2's jazzy sources (its generated
grasp_epsilon__description.c): DDS matches endpoints of a type by name and this hash."""


def test_franka_msgs_copy_has_franka_ros2s_type_hash() -> None:
    import json
    import sys

    description = Path(sys.prefix) / "share" / "franka_msgs" / "msg" / "GraspEpsilon.json"
    if not description.exists():
        pytest.skip(f"franka_msgs is installed elsewhere (no {description}): the real package is in use")
    hashes = {h["type_name"]: h["hash_string"] for h in json.loads(description.read_text())["type_hashes"]}
    assert hashes["franka_msgs/msg/GraspEpsilon"] == FRANKA_GRASP_EPSILON_HASH
