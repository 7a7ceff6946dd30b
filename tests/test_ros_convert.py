"""Message <-> core converters of every node round-trip, and the recorder reads stamps from raw CDR."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytestmark = pytest.mark.ros


def test_joint_state_and_torque_command_round_trip() -> None:
    from qdp_common.ros.convert import MessageError
    from qdp_common.ros.joints import joint_state_arrays, joint_state_msg, torque_command_arrays, torque_command_msg

    q, dq, tau = np.linspace(-1, 1, 7), np.linspace(0, 0.6, 7), np.linspace(-5, 5, 7)
    stamp, q2, dq2 = joint_state_arrays(joint_state_msg(1_234_567_891, q, dq, tau))
    assert stamp == 1_234_567_891 and np.array_equal(q2, q) and np.array_equal(dq2, dq)
    stamp, tau2 = torque_command_arrays(torque_command_msg(5_000_001, tau))
    assert stamp == 5_000_001 and np.array_equal(tau2, tau)
    bad = torque_command_msg(0, tau)
    bad.effort[3] = math.nan
    with pytest.raises(MessageError, match="7 finite efforts"):
        torque_command_arrays(bad)
    bad = torque_command_msg(0, tau)
    bad.name[0] = "elbow"
    expected = "lacks panda_joint1: expected the 7 arm joints panda_joint1 .. panda_joint7"
    with pytest.raises(MessageError, match=expected):
        torque_command_arrays(bad)


def _real_cell_joint_state(prefix: str, order: list[int], q: np.ndarray):
    """A joint state as franka_ros2's merged /joint_states gives it: the arm joints in `order`, then the fingers."""
    from sensor_msgs.msg import JointState

    names = [f"{prefix}_joint{i + 1}" for i in order] + [f"{prefix}_finger_joint1", f"{prefix}_finger_joint2"]
    return JointState(name=names, position=[q[i] for i in order] + [0.04, 0.04],
                      velocity=[10.0 * q[i] for i in order] + [0.0, 0.0], effort=[0.0] * 9)


@pytest.mark.parametrize("prefix", ["panda", "fr3"])
def test_joint_states_are_read_by_name_in_any_order_with_the_fingers_ignored(prefix: str) -> None:
    from qdp_common.ros.joints import joint_positions, joint_state_arrays

    q = np.linspace(-1.0, 1.0, 7)
    msg = _real_cell_joint_state(prefix, [6, 2, 0, 5, 1, 4, 3], q)
    msg.name.append("other_robot_joint1")  # an extra joint is ignored
    msg.position.append(9.0)
    msg.velocity.append(9.0)
    msg.effort.append(9.0)
    _stamp, q2, dq2 = joint_state_arrays(msg, prefix)
    assert np.array_equal(q2, q) and np.allclose(dq2, 10.0 * q)
    assert np.array_equal(joint_positions(msg, prefix), q)


def test_a_missing_joint_or_the_other_prefix_is_one_error_naming_it() -> None:
    from qdp_common.ros.convert import MessageError
    from qdp_common.ros.joints import joint_positions, joint_state_arrays

    q = np.zeros(7)
    no_joint4 = _real_cell_joint_state("fr3", [0, 1, 2, 4, 5, 6], q)
    with pytest.raises(MessageError, match=r"lacks fr3_joint4: expected the 7 arm joints fr3_joint1 \.\. fr3_joint7 "
                                           r"\(robot.joint_prefix 'fr3', one of \['panda', 'fr3'\]\)"):
        joint_state_arrays(no_joint4, "fr3")
    with pytest.raises(MessageError, match="lacks panda_joint1, panda_joint2, .*panda_joint7: .*robot.joint_prefix "
                                           "'panda'"):
        joint_positions(_real_cell_joint_state("fr3", list(range(7)), q), "panda")
    no_velocity = _real_cell_joint_state("fr3", list(range(7)), q)
    no_velocity.velocity = []
    assert np.array_equal(joint_positions(no_velocity, "fr3"), q)  # positions are all the self-filter needs
    with pytest.raises(MessageError, match="9 names but 0 velocity values"):
        joint_state_arrays(no_velocity, "fr3")


def test_the_sim_publishes_the_configured_prefix_with_the_fingers() -> None:
    from qdp_common.ros.joints import joint_state_arrays, joint_state_msg, torque_command_arrays, torque_command_msg

    q = np.linspace(0.0, 0.6, 7)
    msg = joint_state_msg(7, q, np.zeros(7), np.zeros(7), "fr3", finger_m=0.01)
    assert list(msg.name) == [f"fr3_joint{i}" for i in range(1, 8)] + ["fr3_finger_joint1", "fr3_finger_joint2"]
    assert list(msg.position[7:]) == [0.01, 0.01]
    assert np.array_equal(joint_state_arrays(msg, "fr3")[1], q)
    assert np.array_equal(torque_command_arrays(torque_command_msg(7, q, "fr3"), "fr3")[1], q)
    with pytest.raises(ValueError, match=r"joint prefix 'ur5' is not one of \['panda', 'fr3'\]"):
        joint_state_msg(7, q, q, q, "ur5")


def test_the_joint_prefix_parameter_allows_panda_and_fr3_only() -> None:
    from qdp_common.config import ConfigError, dataclass_from_dict
    from qdp_common.core.robot import JointNaming

    assert dataclass_from_dict(JointNaming, {"joint_prefix": "fr3"}, "robot").arm[0] == "fr3_joint1"
    with pytest.raises(ConfigError, match="joint_prefix"):
        dataclass_from_dict(JointNaming, {"joint_prefix": "fr3_"}, "robot")


def test_cloth_cloud_round_trip_keeps_vertex_order_and_colour() -> None:
    from qdp_franka_sim.ros.convert import cloth_cloud_arrays, cloth_cloud_msg

    rng = np.random.default_rng(0)
    v = rng.uniform(-0.5, 0.5, (64, 3))
    msg = cloth_cloud_msg(42, v, 8, (1.0, 0.5, 0.0, 1.0))
    assert (msg.height, msg.width) == (8, 8)
    stamp, v2, rgba = cloth_cloud_arrays(msg)
    assert stamp == 42 and np.allclose(v2, v, atol=1e-7)
    assert rgba == pytest.approx((1.0, 128 / 255, 0.0, 1.0))


def test_images_round_trip_in_the_drivers_encodings() -> None:
    from qdp_perception.ros.convert import colour_msg, depth_array, depth_msg, rgb_array

    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (6, 10, 3), dtype=np.uint8)
    msg = colour_msg(rgb, 7, "rgb_camera_link")
    assert msg.encoding == "bgra8" and msg.step == 40 and bytes(msg.data)[:3] == bytes(rgb[0, 0, ::-1])
    assert np.array_equal(rgb_array(msg), rgb)
    depth = rng.uniform(0.9, 1.1, (6, 10)).astype(np.float32)
    assert np.array_equal(depth_array(depth_msg(depth, 7, "f", "32FC1")), depth)
    mm = depth_array(depth_msg(depth, 7, "f", "16UC1"))
    assert np.abs(mm - depth).max() <= 0.0005 + 1e-7


def test_camera_info_and_pose_give_back_the_camera() -> None:
    from qdp_common.core.camera import CameraConfig
    from qdp_perception.ros.convert import camera_from_msgs, camera_info_msg, pose_msg

    camera = CameraConfig().camera()
    back = camera_from_msgs(camera_info_msg(camera, 0, "rgb_camera_link"), pose_msg(camera.T_world_cam, 0))
    assert back.intrinsics == camera.intrinsics
    assert np.allclose(back.T_world_cam, camera.T_world_cam, atol=1e-12)
    pixels = np.array([[10.5, 20.5], [640.0, 360.0]])
    assert np.allclose(back.pixel_to_plane(pixels), camera.pixel_to_plane(pixels))


def test_goal_and_status_messages_round_trip() -> None:
    from qdp_interfaces.msg import PrimitiveStatus
    from qdp_primitives.core.primitives import GoalError, PrimitiveGoal
    from qdp_primitives.ros.convert import goal_from_msg, goal_msg, status_msg

    goal = PrimitiveGoal("dynamic", np.array([0.4, -0.1, 0.01]), np.array([0.6, 0.1, 0.0]), mid_speed_mps=0.2)
    msg = goal_msg(goal, "g-7", 3_000_000_000, 2_500_000_000, (10, 20), (30, 40))
    back = goal_from_msg(msg)
    assert back.primitive == "dynamic" and back.mid_speed_mps == 0.2
    assert np.array_equal(back.pick_m, goal.pick_m) and np.array_equal(back.place_m, goal.place_m)
    assert (msg.pick_u, msg.pick_v, msg.place_u, msg.place_v) == (10, 20, 30, 40) and msg.image_stamp.sec == 2
    msg.header.frame_id = "camera"
    with pytest.raises(GoalError, match="not 'world'"):
        goal_from_msg(msg)
    status = status_msg("g-7", PrimitiveStatus.SUCCEEDED, 9, "", 1.0, (0.3, 0.5), (0.001, 0.004), True)
    assert (status.coverage_before, status.coverage_after, status.grasp_success) == (0.3, 0.5, True)


def test_recorder_reads_the_stamp_of_raw_cdr_and_rosbags_types_match_rclpy() -> None:
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from qdp_bringup.core.bag import typestore
    from qdp_bringup.ros.recorder_node import TOPICS, message_class, stamp_ns
    from qdp_common.ros.convert import time_from_ns
    from qdp_interfaces.msg import EpisodeState

    msg = EpisodeState(episode_id="e")
    msg.header.stamp = time_from_ns(12_000_000_345)
    assert stamp_ns(serialize_message(msg)) == 12_000_000_345
    assert stamp_ns(serialize_message(Clock(clock=time_from_ns(77)))) == 77
    store = typestore()
    assert {t for t, _q, _r in TOPICS.values()} <= set(store.types), "every recorded type is known to rosbags"
    from qdp_common.ros.joints import joint_state_msg
    from qdp_perception.ros.convert import colour_msg

    # rosbags deserialises what rclpy serialised (our own types registered from the .msg files).
    for sent, msgtype in ((msg, "qdp_interfaces/msg/EpisodeState"),
                          (joint_state_msg(5, np.ones(7), np.zeros(7), np.zeros(7)), "sensor_msgs/msg/JointState"),
                          (colour_msg(np.zeros((4, 4, 3), np.uint8), 5, "f"), "sensor_msgs/msg/Image")):
        assert message_class(msgtype) is type(sent)
        back = store.deserialize_cdr(serialize_message(sent), msgtype)
        assert back.header.stamp.sec == sent.header.stamp.sec


def test_recorder_strides_images_without_changing_their_pixels() -> None:
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Image

    from qdp_bringup.ros.recorder_node import strided_image
    from qdp_perception.ros.convert import colour_msg, depth_array, depth_msg, rgb_array

    rng = np.random.default_rng(2)
    rgb = rng.integers(0, 256, (36, 64, 3), dtype=np.uint8)
    small = deserialize_message(strided_image(serialize_message(colour_msg(rgb, 9, "f")), 4), Image)
    assert (small.width, small.height, small.encoding, small.header.stamp.nanosec) == (16, 9, "bgra8", 9)
    assert np.array_equal(rgb_array(small), rgb[::4, ::4])
    depth = rng.uniform(0.9, 1.1, (36, 64)).astype(np.float32)
    small = deserialize_message(strided_image(serialize_message(depth_msg(depth, 9, "f")), 3), Image)
    assert np.array_equal(depth_array(small), depth[::3, ::3])
