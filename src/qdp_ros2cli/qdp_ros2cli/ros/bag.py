"""`ros2 bag record | info | play`: rosbag2 bags through qdp's BagWriter (the recorder's core) and rosbags.

record: every topic discovered (`-a`, hidden ones left out as rosbag2 does) or the ones named, subscribed raw
as soon as the topic (its type) is seen, with a QoS its publishers of that moment all match (reliable and
volatile without any) and their QoS stored in metadata.yaml, each message stamped
with its receive time (the node's clock: sim time with --use-sim-time); Ctrl-C closes the bag.
play: the messages in bag-time order at `--rate`, each topic published with the QoS the bag holds for it,
/clock with the playback time at `--clock` Hz when asked (the recorded /clock is then left out).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from qdp_common.cli import writable_dir_problem
from qdp_ros2cli.core.ament import CliError
from qdp_ros2cli.core.baginfo import format_bag_info, read_metadata
from qdp_ros2cli.core.fields import interface_class
from qdp_ros2cli.ros.session import cli_node, visible, wait_until

DISCOVER_PERIOD_S = 0.5
CHECKPOINT_PERIOD_S = 1.0
LOG = "[INFO] [rosbag2_{}]: "


def _absolute(name: str) -> str:
    return name if name.startswith("/") else f"/{name}"


def bag_info(args: argparse.Namespace) -> int:
    print(format_bag_info(read_metadata(Path(args.bag_path))), end="")
    return 0


def _output(args: argparse.Namespace) -> Path:
    out = Path(args.output) if args.output else Path(time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))
    if out.exists():
        raise CliError(f"Output folder '{out}' already exists.")
    problem = writable_dir_problem(out.parent)
    if problem:
        raise CliError(f"Output folder '{out}' cannot be created: {problem}")
    return out


class _Recorder:
    """Subscriptions added as topics appear, written into a BagWriter."""

    def __init__(self, node: Any, writer: Any, topics: list[str]) -> None:
        self.node, self.writer, self.topics = node, writer, topics
        self.subscribed: set[str] = set()
        self.skipped: set[str] = set()
        self.pending: dict[str, str] = {}
        """Subscribed topics without a publisher yet: {topic: type}, added to the bag with their first message."""

    def _add(self, name: str, msgtype: str) -> None:
        # deferred: rclpy (which bag_qos imports) is initialised by the verb, after the localhost DDS settings
        from qdp_bringup.ros.bag_qos import offered_profiles

        self.writer.offer_qos(name, offered_profiles(self.node.get_publishers_info_by_topic(name)))
        self.writer.add_topic(name, msgtype)
        self.pending.pop(name, None)

    def close(self) -> None:
        """Close the bag; topics that never had a message are listed too (as rosbag2 lists them)."""
        for name, msgtype in sorted(self.pending.items()):
            self.writer.add_topic(name, msgtype)
        self.writer.close()

    def discover(self) -> None:
        from qdp_ros2cli.ros.topic import adapted_qos

        for name, types in self.node.get_topic_names_and_types():
            if name in self.subscribed or name in self.skipped or not self._wanted(name):
                continue
            publishers = self.node.get_publishers_info_by_topic(name)
            try:
                if len(types) != 1:
                    raise CliError(f"it has {len(types)} types ({', '.join(types)})")
                cls = interface_class(types[0])
            except CliError as exc:
                self.skipped.add(name)
                print(f"[WARN] [rosbag2_recorder]: not recording '{name}': {exc}", flush=True)
                continue
            if publishers:
                self._add(name, types[0])
            else:
                self.pending[name] = types[0]
            self.node.create_subscription(cls, name, self._write(name, types[0]), adapted_qos(self.node, name),
                                          raw=True)
            self.subscribed.add(name)
            print(LOG.format("recorder") + f"Subscribed to topic '{name}'", flush=True)

    def _wanted(self, name: str) -> bool:
        return name in self.topics if self.topics else visible(name)

    def _write(self, topic: str, msgtype: str):
        def write(data: bytes) -> None:
            if topic in self.pending:
                self._add(topic, msgtype)
            self.writer.write(topic, msgtype, self.node.get_clock().now().nanoseconds, data)

        return write


def bag_record(args: argparse.Namespace) -> int:
    # deferred: rosbags is imported only by the bag verbs
    from qdp_bringup.core.bag import BagWriter

    topics = sorted({_absolute(t) for t in args.topics})
    if args.all == bool(topics):
        raise CliError("Give either -a / --all or the topics to record, e.g. `ros2 bag record /primitive_status`")
    out = _output(args)
    with cli_node(use_sim_time=args.use_sim_time) as (node, executor):
        writer = BagWriter(out, args.storage)
        recorder = _Recorder(node, writer, topics)
        print(LOG.format("recorder") + f"Recording into '{out}' ({args.storage}); Ctrl-C stops", flush=True)
        next_discovery = next_checkpoint = time.monotonic()
        try:
            while True:
                now = time.monotonic()
                if now >= next_discovery:
                    recorder.discover()
                    next_discovery = now + DISCOVER_PERIOD_S
                if now >= next_checkpoint:
                    writer.checkpoint()
                    next_checkpoint = now + CHECKPOINT_PERIOD_S
                executor.spin_once(timeout_sec=0.05)
        except KeyboardInterrupt:
            pass
        finally:
            recorder.close()
        print(LOG.format("recorder") + f"Recording stopped: {writer.count} messages on {len(recorder.subscribed)} "
              f"topics in '{out}'", flush=True)
    return 0


def _open(path: Path) -> Any:
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    read_metadata(path)
    reader = Reader(path)
    try:
        reader.open()
    except ReaderError as exc:
        raise CliError(f"'{path}' is not a readable rosbag2 bag: {exc}") from None
    return reader


def _selected(reader: Any, args: argparse.Namespace) -> list[Any]:
    in_bag = sorted({c.topic for c in reader.connections})
    wanted = {_absolute(t) for t in args.topics} if args.topics else set(in_bag)
    missing = sorted(wanted - set(in_bag))
    if missing:
        raise CliError(f"Topics {missing} are not in the bag (its topics: {', '.join(in_bag)})")
    if args.clock is not None:
        wanted.discard("/clock")  # the player's own /clock replaces the recorded one
    return [c for c in reader.connections if c.topic in wanted]


def bag_play(args: argparse.Namespace) -> int:
    # deferred: rclpy (which bag_qos imports) is initialised by the verb, after the localhost DDS settings
    from qdp_bringup.ros.bag_qos import from_bag_qos

    if args.rate <= 0 or (args.clock is not None and args.clock <= 0):
        raise CliError(f"--rate ({args.rate}) and --clock ({args.clock}) must be positive")
    reader = _open(Path(args.bag_path))
    try:
        connections = _selected(reader, args)
        classes = {c.topic: interface_class(c.msgtype) for c in connections}  # an unknown type fails before DDS
        with cli_node() as (node, executor):
            pubs = {c.topic: node.create_publisher(classes[c.topic], c.topic, from_bag_qos(c.ext.offered_qos_profiles))
                    for c in connections}
            clock = _Clock(node, args.clock) if args.clock is not None else None
            wait_until(executor, lambda: False, args.delay)
            count = _play(reader, connections, pubs, executor, args.rate, clock)
            wait_until(executor, lambda: False, 0.2)  # let the last messages reach the wire
        print(LOG.format("player") + f"Played {count} messages of {len(pubs)} topics from '{args.bag_path}'",
              flush=True)
    finally:
        reader.close()
    return 0


class _Clock:
    """/clock at `hz` with the playback's bag time."""

    def __init__(self, node: Any, hz: float) -> None:
        from rclpy.qos import QoSProfile
        from rosgraph_msgs.msg import Clock

        self.msg = Clock()
        self.pub = node.create_publisher(Clock, "/clock", QoSProfile(depth=10))
        self.period_s = 1.0 / hz
        self.next_s = 0.0

    def tick(self, now_s: float, bag_ns: int) -> None:
        if now_s >= self.next_s:
            self.msg.clock.sec, self.msg.clock.nanosec = divmod(int(bag_ns), 1_000_000_000)
            self.pub.publish(self.msg)
            self.next_s = now_s + self.period_s


def _play(reader: Any, connections: list[Any], pubs: dict[str, Any], executor: Any, rate: float,
          clock: _Clock | None) -> int:
    start_ns = reader.start_time
    start_s = time.monotonic()
    count = 0
    try:
        for connection, stamp_ns, raw in reader.messages(connections=connections):
            due_s = start_s + (stamp_ns - start_ns) / 1e9 / rate
            while (now := time.monotonic()) < due_s:
                if clock is not None:
                    clock.tick(now, start_ns + (now - start_s) * rate * 1e9)
                executor.spin_once(timeout_sec=min(due_s - now, clock.period_s if clock else 0.05))
            if clock is not None:
                clock.tick(time.monotonic(), stamp_ns)
            pubs[connection.topic].publish(bytes(raw))
            count += 1
    except KeyboardInterrupt:
        pass
    return count
