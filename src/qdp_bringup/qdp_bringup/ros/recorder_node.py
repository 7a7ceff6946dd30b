"""recorder_node: records the graph's topics as raw CDR into a rosbag2 bag (rosbags writer, MCAP by default).

Every message is stored with its own header stamp (sim time) as the bag timestamp, so a bag replays in
sim time and its order does not depend on DDS delivery. Images (and their camera infos) are kept at most
every `image_period_s` of sim time, joint states every `joint_state_period_s`, cloth states every
`cloth_period_s` (0 keeps all); everything else in full. The frames a report needs are kept whatever the
period: the newest frame before each goal (the one the policy decided on, held back until then) and the
first frame after each goal's final status. Ctrl-C / SIGTERM close the bag properly after recording
`drain_s` more (what was already sent); every
`checkpoint_period_s` of wall time the data is put on disk, so a SIGKILL loses at most that much and
`qdp_bag_repair` makes the rest readable (see qdp_bringup.core.bag). The three periods are live parameters
(`ros2 param set`): a new period takes effect at the next checkpoint; the other parameters are read-only.
"""

from __future__ import annotations

import importlib
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

from qdp_bringup.core.bag import BagWriter
from qdp_bringup.ros.bag_qos import to_bag_qos
from qdp_common.cli import refusal, writable_dir_problem
from qdp_common.config import ConfigError
from qdp_common.fields import bounded, check_bounds
from qdp_common.ros import qos
from qdp_common.ros.params import declare_live_config, parameters_checked
from qdp_common.ros.runner import run_node

IMAGE = "image"
JOINTS = "joints"
CLOTH = "cloth"
TOPICS: dict[str, tuple[str, QoSProfile, str | None]] = {
    # topic: (type, QoS to subscribe with, rate class or None for every message)
    "/clock": ("rosgraph_msgs/msg/Clock", qos.CONTROL, None),
    "joint_states": ("sensor_msgs/msg/JointState", qos.SENSOR, JOINTS),
    "cloth/points": ("sensor_msgs/msg/PointCloud2", qos.SENSOR, CLOTH),
    "episode": ("qdp_interfaces/msg/EpisodeState", qos.LATCHED, None),
    "rgb/image_raw": ("sensor_msgs/msg/Image", qos.SENSOR, IMAGE),
    "rgb/camera_info": ("sensor_msgs/msg/CameraInfo", qos.SENSOR, IMAGE),
    "depth_to_rgb/image_raw": ("sensor_msgs/msg/Image", qos.SENSOR, IMAGE),
    "depth_to_rgb/camera_info": ("sensor_msgs/msg/CameraInfo", qos.SENSOR, IMAGE),
    "camera_pose": ("geometry_msgs/msg/PoseStamped", qos.LATCHED, None),
    "primitive_goal": ("qdp_interfaces/msg/PrimitiveGoal", qos.GOALS, None),
    "primitive_status": ("qdp_interfaces/msg/PrimitiveStatus", qos.EVENTS, None),
    "policy/decision": ("geometry_msgs/msg/PoseArray", qos.EVENTS, None),
    "policy/q_pick": ("sensor_msgs/msg/Image", qos.EVENTS, None),
    "policy/q_place": ("sensor_msgs/msg/Image", qos.EVENTS, None),
    "policy/episode_end": ("qdp_interfaces/msg/PolicyEpisodeEnd", qos.LATCHED, None),
    "perception/coverage": ("qdp_interfaces/msg/ClothCoverage", qos.EVENTS, None),
}
"""What the recorder can record: every topic of the graph but the 1 kHz control loop (control/joint_state,
control/torque_command; the joint states it records carry the applied torques in their effort field)."""


@dataclass(frozen=True)
class RecorderConfig:
    """recorder_node's parameters."""

    bag_path: str = "runs/bag"
    """Directory of the new bag (must not exist)."""
    storage: Literal["mcap", "sqlite3"] = "mcap"
    """rosbag2 storage plugin."""
    topics: tuple[str, ...] = tuple(TOPICS)
    """Topics to record (relative names resolve in the node's namespace)."""
    image_period_s: float = bounded(1.0, 0.0, 60.0)
    """Sim time between recorded images per image topic (camera infos alike) [s]; 0 keeps all."""
    joint_state_period_s: float = bounded(0.01, 0.0, 10.0)
    """Sim time between recorded joint states [s]; 0 keeps all (1 kHz)."""
    cloth_period_s: float = bounded(0.5, 0.0, 60.0)
    """Sim time between recorded cloth point clouds [s]; 0 keeps all."""
    image_stride: int = bounded(1, 1, 16)
    """Keep every n-th pixel of each image row and column (1: the raw CDR bytes; n > 1 re-serialises the
    Image at 1/n of its size and its camera_info scaled alike: width, height, K, P, ROI) [-]."""
    checkpoint_period_s: float = bounded(1.0, 0.05, 60.0)
    """Wall time between checkpoints that put the recorded data on disk [s] (what a SIGKILL can lose)."""
    drain_s: float = bounded(2.0, 0.0, 10.0)
    """Wall time the recorder goes on recording after Ctrl-C / SIGTERM before it closes the bag, so that
    messages already on their way (the last goal's final status) are not lost; a second Ctrl-C skips it [s]."""

    def __post_init__(self) -> None:
        check_bounds(self)
        unknown = sorted(set(self.topics) - set(TOPICS))
        if unknown:
            raise ValueError(f"topics {unknown} are not recordable; known: {sorted(TOPICS)}")


LIVE = ("image_period_s", "joint_state_period_s", "cloth_period_s")
"""The recorder's parameters that `ros2 param set` changes while it records (at the next checkpoint)."""

_STAMP = struct.Struct("<iI")
_CDR_HEADER_BYTES = 4


def stamp_ns(data: bytes) -> int | None:
    """Sim time of a CDR message whose first field is a stamp (a Header, or Clock's Time): 4 encapsulation
    bytes, then int32 sec, uint32 nanosec (little endian). None for a big-endian or other payload."""
    if len(data) < _CDR_HEADER_BYTES + _STAMP.size or data[1] != 1:  # 0x0001: CDR little endian
        return None
    sec, nsec = _STAMP.unpack_from(data, _CDR_HEADER_BYTES)
    return sec * 1_000_000_000 + nsec


def strided_image(data: bytes, stride: int) -> bytes:
    """A serialised sensor_msgs/Image with every `stride`-th row and column of the serialised `data`."""
    import numpy as np
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Image

    msg = deserialize_message(data, Image)
    pixel_bytes = msg.step // msg.width
    rows = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)[::stride, : msg.width * pixel_bytes]
    small = rows.reshape(rows.shape[0], msg.width, pixel_bytes)[:, ::stride]
    msg.height, msg.width = small.shape[:2]
    msg.step = msg.width * pixel_bytes
    msg.data = np.ascontiguousarray(small).tobytes()
    return serialize_message(msg)


def scaled_camera_info(data: bytes, stride: int) -> bytes:
    """A serialised sensor_msgs/CameraInfo for images that keep every `stride`-th row and column.

    In qdp's pixel convention (pixel i spans [i, i + 1), `Camera.pixel_index`) the kept full-size pixel s * i,
    centred at s * i + 0.5, is pixel i of the small image, centred at i + 0.5: u_small = (u_full - 0.5) / s + 0.5.
    So K and P become S @ K and S @ P with S = [[1/s, 0, c], [0, 1/s, c], [0, 0, 1]], c = 0.5 - 0.5 / s; width,
    height and the ROI are those of the strided image.
    """
    import numpy as np
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import CameraInfo

    msg = deserialize_message(data, CameraInfo)
    msg.width, msg.height = -(-msg.width // stride), -(-msg.height // stride)
    c = 0.5 - 0.5 / stride
    scale = np.array([[1 / stride, 0.0, c], [0.0, 1 / stride, c], [0.0, 0.0, 1.0]])
    msg.k = (scale @ np.array(msg.k, float).reshape(3, 3)).ravel()
    msg.p = (scale @ np.array(msg.p, float).reshape(3, 4)).ravel()
    roi, up = msg.roi, lambda n: -(-n // stride)  # the kept pixels s * i inside [offset, offset + size)
    roi.x_offset, roi.width = up(roi.x_offset), up(roi.x_offset + roi.width) - up(roi.x_offset)
    roi.y_offset, roi.height = up(roi.y_offset), up(roi.y_offset + roi.height) - up(roi.y_offset)
    return serialize_message(msg)


def strided(data: bytes, msgtype: str, stride: int) -> bytes:
    """An Image or CameraInfo as recorded with `image_stride` = `stride` (anything else unchanged)."""
    if stride > 1 and msgtype == "sensor_msgs/msg/Image":
        return strided_image(data, stride)
    if stride > 1 and msgtype == "sensor_msgs/msg/CameraInfo":
        return scaled_camera_info(data, stride)
    return data


def _final_status(data: bytes) -> bool:
    """True for a serialised PrimitiveStatus in a final state (REJECTED, SUCCEEDED, FAILED)."""
    from rclpy.serialization import deserialize_message

    from qdp_interfaces.msg import PrimitiveStatus  # deferred with rclpy's: the bag's core reads no messages

    return deserialize_message(data, PrimitiveStatus).state in (PrimitiveStatus.REJECTED, PrimitiveStatus.SUCCEEDED,
                                                                 PrimitiveStatus.FAILED)


def message_class(msgtype: str) -> type:
    """The rclpy message class of 'pkg/msg/Type'."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


NEW_BAG = "a new directory whose parent can be created and written"


def bag_path_problem(path: Path) -> str | None:
    """Why a new bag cannot be made at `path` (it exists, or its parent cannot be written), or None."""
    if path.exists():
        return "it exists already; bags are never overwritten"
    return writable_dir_problem(path.parent)


class RecorderNode(Node):
    """Raw subscriptions into a BagWriter, throttled by sim time, checkpointed by wall time."""

    def __init__(self) -> None:
        super().__init__("recorder_node", parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.live = declare_live_config(self, RecorderConfig, LIVE, "at the recorder's next checkpoint")
        self.cfg = self.live.value
        problem = bag_path_problem(Path(self.cfg.bag_path))
        if problem:
            raise ConfigError(f"node {self.get_name()!r} parameter bag_path: "
                              f"{refusal(self.cfg.bag_path, NEW_BAG, problem)}")
        parameters_checked(self)
        self.drain_s = self.cfg.drain_s
        self.bag = BagWriter(Path(self.cfg.bag_path), self.cfg.storage)
        self.write_error: OSError | None = None
        """Why writing stopped (the disk is full): the node stays up, writes nothing more and exits 1."""
        self.exit_code = 0
        self._period_ns = self._periods_ns(self.cfg)
        self._next: dict[str, int] = {}
        self._held: dict[str, tuple[str, str, int, bytes]] = {}
        """Per image topic: the newest frame the period skipped (written if a goal comes before the next one)."""
        self._force: set[str] = set()
        """Image topics whose next frame is kept regardless of the period (a goal has just ended)."""
        self._image_topics = [t for t in self.cfg.topics if TOPICS[t][2] == IMAGE]
        for topic in self.cfg.topics:
            msgtype, profile, rate_class = TOPICS[topic]
            # The graph publishes with the profiles it is recorded with (qdp_common.ros.qos): a player can reuse them.
            self.bag.offer_qos(self.resolve_topic_name(topic), [to_bag_qos(profile)])
            self.create_subscription(message_class(msgtype), topic, self._writer(topic, msgtype), profile, raw=True)
        self.create_timer(self.cfg.checkpoint_period_s, self._checkpoint, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"recording {len(self.cfg.topics)} topics into {self.cfg.bag_path} ({self.cfg.storage})")

    @staticmethod
    def _periods_ns(cfg: RecorderConfig) -> dict[str | None, int]:
        """{rate class: its period [ns]}; None (every message): 0."""
        return {None: 0, IMAGE: round(cfg.image_period_s * 1e9), JOINTS: round(cfg.joint_state_period_s * 1e9),
                CLOTH: round(cfg.cloth_period_s * 1e9)}

    def _checkpoint(self) -> None:
        """The data on disk; then the periods set since the last checkpoint take effect (the live parameters)."""
        self._guarded(self.bag.checkpoint)
        new = self.live.take()
        if new is not None:
            self.cfg, self._period_ns = new, self._periods_ns(new)

    def _writer(self, topic: str, msgtype: str):
        name = self.resolve_topic_name(topic)
        rate_class = TOPICS[topic][2]
        stride = self.cfg.image_stride if rate_class == IMAGE else 1

        def write(data: bytes) -> None:
            period_ns = self._period_ns[rate_class]
            stamp = stamp_ns(data)
            if stamp is None:
                stamp = time.time_ns()
            if period_ns:
                if stamp < self._next.get(topic, 0) - period_ns:
                    self._next[topic] = 0  # sim time restarted
                if stamp < self._next.get(topic, 0) and topic not in self._force:
                    if rate_class == IMAGE:
                        self._held[topic] = (name, msgtype, stamp, strided(data, msgtype, stride))
                    return
                self._force.discard(topic)
                self._held.pop(topic, None)
                self._next[topic] = stamp + period_ns
            data = strided(data, msgtype, stride)
            self._guarded(self.bag.write, name, msgtype, stamp, data)
            if topic == "primitive_goal":
                for held in [self._held.pop(t) for t in self._image_topics if t in self._held]:
                    self._guarded(self.bag.write, *held)
            elif topic == "primitive_status" and _final_status(data):
                self._force.update(self._image_topics)

        return write

    def _guarded(self, action, *args: object) -> None:
        """`action(*args)` unless writing has stopped; an OSError (no space left, I/O error) stops it for good."""
        if self.write_error is not None:
            return
        try:
            action(*args)
        except OSError as exc:
            self.write_error, self.exit_code = exc, 1
            self.get_logger().error(
                f"bag {self.cfg.bag_path}: {exc.strerror or exc} after {self.bag.count} messages: recording stopped "
                "(the rest of the graph goes on). What was on disk at the last checkpoint is kept: copy the bag to a "
                "disk with space and run `qdp_bag_repair` on the copy")

    def close(self) -> None:
        if self.write_error is not None:
            self.get_logger().error(f"bag {self.cfg.bag_path} left unclosed after {self.write_error.strerror}: "
                                    "repair a copy of it (qdp_bag_repair) on a disk with space")
            return
        self.bag.close()
        self.get_logger().info(f"bag {self.cfg.bag_path} closed: {self.bag.count} messages")


def main(argv: list[str] | None = None) -> int:
    """Entry point of `recorder_node` (`ros2 run qdp_bringup recorder_node`)."""
    return run_node(RecorderNode, argv, prog="recorder_node")


if __name__ == "__main__":
    raise SystemExit(main())
