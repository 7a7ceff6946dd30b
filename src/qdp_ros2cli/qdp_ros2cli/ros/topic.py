"""`ros2 topic list | info | echo | hz | pub`, with ros2cli's output formats."""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

from qdp_ros2cli.core.ament import CliError
from qdp_ros2cli.core.fields import field_of, interface_class, parse_yaml, set_fields, to_yaml, type_name
from qdp_ros2cli.ros.session import DISCOVERY_S, cli_node, settle, topic_types, visible, wait_until


def _absolute(topic: str) -> str:
    """`topic` as a full name; CliError (before any DDS) for a name ROS refuses."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name

    name = topic if topic.startswith("/") else f"/{topic}"
    try:
        validate_full_topic_name(name)
    except InvalidTopicNameException as exc:
        raise CliError(" ".join(str(exc).split()[:-1])) from None  # its last word is a caret under the name
    return name


def topic_list(args: argparse.Namespace) -> int:
    with cli_node() as (node, executor):
        settle(node, executor)
        for name, types in sorted(topic_types(node).items()):
            if args.include_hidden_topics or visible(name):
                print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def _wait_for_topic(node: Any, executor: Any, topic: str, timeout_s: float = DISCOVERY_S) -> list[str]:
    """The types of `topic` once discovered; CliError naming the known topics otherwise."""
    types = wait_until(executor, lambda: topic_types(node).get(topic), timeout_s)
    if not types:
        known = sorted(t for t in topic_types(node) if visible(t))
        raise CliError(f"Unknown topic '{topic}' (not seen within {timeout_s:.0f} s; topics: {', '.join(known)})")
    return types


def topic_info(args: argparse.Namespace) -> int:
    topic = _absolute(args.topic_name)
    with cli_node() as (node, executor):
        types = _wait_for_topic(node, executor, topic)
        settle(node, executor)  # the endpoints of a topic just discovered still arrive
        types = topic_types(node).get(topic, types)
        end = "\n\n" if args.verbose else "\n"
        print(f"Type: {types[0] if len(types) == 1 else types}", end=end)
        print(f"Publisher count: {node.count_publishers(topic)}", end=end)
        if args.verbose:
            for info in node.get_publishers_info_by_topic(topic):
                print(info, end=end)
        print(f"Subscription count: {node.count_subscribers(topic)}", end=end)
        if args.verbose:
            for info in node.get_subscriptions_info_by_topic(topic):
                print(info, end=end)
    return 0


def adapted_qos(node: Any, topic: str) -> Any:
    """A subscription profile every current publisher of `topic` matches (ros2cli's choose_qos): reliable and
    transient-local only where all publishers are."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    infos = node.get_publishers_info_by_topic(topic)
    reliable = bool(infos) and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    latched = bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE if reliable or not infos
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _echo_qos(node: Any, topic: str, args: argparse.Namespace) -> Any:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    profile = adapted_qos(node, topic)
    if args.qos_reliability:
        profile.reliability = ReliabilityPolicy.BEST_EFFORT if args.qos_reliability == "best_effort" \
            else ReliabilityPolicy.RELIABLE
    if args.qos_durability:
        profile.durability = DurabilityPolicy.TRANSIENT_LOCAL if args.qos_durability == "transient_local" \
            else DurabilityPolicy.VOLATILE
    return profile


def _subscribe_class(node: Any, executor: Any, topic: str, given: str | None) -> type:
    if given:
        return interface_class(given)
    types = _wait_for_topic(node, executor, topic)
    if len(types) > 1:
        raise CliError(f"Cannot echo topic '{topic}', as it contains more than one type: [{', '.join(types)}]")
    return interface_class(types[0])


def topic_echo(args: argparse.Namespace) -> int:
    topic = _absolute(args.topic_name)
    given = interface_class(args.message_type) if args.message_type else None  # a bad type fails before DDS
    if given is not None and args.field:
        field_of(given(), args.field)
    truncate = None if args.full_length else args.truncate_length
    with cli_node() as (node, executor):
        cls = given or _subscribe_class(node, executor, topic, None)
        if args.field:
            field_of(cls(), args.field)
        wait_until(executor, lambda: node.count_publishers(topic), 1.0)
        received: list[Any] = []
        node.create_subscription(cls, topic, received.append, _echo_qos(node, topic, args))
        try:
            while True:
                executor.spin_once(timeout_sec=0.1)
                while received:
                    _print_message(received.pop(0), args, truncate)
                    if args.once:
                        return 0
        except KeyboardInterrupt:
            return 0


def _print_message(msg: Any, args: argparse.Namespace, truncate: int | None) -> None:
    value = field_of(msg, args.field) if args.field else msg
    if not hasattr(value, "get_fields_and_field_types"):
        print(value, end="\n---\n", flush=True)
        return
    print(to_yaml(value, truncate, args.no_arr, args.flow_style), end="---\n", flush=True)


def topic_hz(args: argparse.Namespace) -> int:
    topic = _absolute(args.topic_name)
    with cli_node() as (node, executor):
        cls = _subscribe_class(node, executor, topic, args.message_type)
        stamps: list[float] = []

        def on_message(_msg: bytes) -> None:
            stamps.append(time.monotonic())
            del stamps[: -args.window - 1]

        node.create_subscription(cls, topic, on_message, adapted_qos(node, topic), raw=True)
        next_print = time.monotonic() + 1.0
        try:
            while True:
                executor.spin_once(timeout_sec=0.05)
                if time.monotonic() >= next_print:
                    next_print += 1.0
                    _print_rate(stamps)
        except KeyboardInterrupt:
            return 0


def _print_rate(stamps: list[float]) -> None:
    if len(stamps) < 2:
        return
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    mean = sum(gaps) / len(gaps)
    std = math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
    print(f"average rate: {1.0 / mean:.3f}\n\tmin: {min(gaps):.3f}s max: {max(gaps):.3f}s std dev: {std:.5f}s "
          f"window: {len(stamps)}", flush=True)


def pub_qos(args: argparse.Namespace) -> Any:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=args.qos_depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT if args.qos_reliability == "best_effort"
                      else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if args.qos_durability == "transient_local"
                      else DurabilityPolicy.VOLATILE)


def build_message(type_text: str, yaml_text: str, now: Any, default_kind: str = "msg") -> Any:
    """The message `type_text` filled from `yaml_text` (CliError for a bad type, YAML, field or value)."""
    cls = interface_class(type_text, default_kind)
    msg = cls()
    set_fields(msg, parse_yaml(yaml_text), now)
    return msg


MATCH_QUIET_S = 0.5
MATCH_SETTLE_S = 2.0


def _settle_matches(executor: Any, pub: Any) -> None:
    """Once `-w N` readers matched, wait (at most MATCH_SETTLE_S) until no more are matching: the other readers of
    a volatile topic that are being discovered at the same moment would miss a single message."""
    deadline = time.monotonic() + MATCH_SETTLE_S
    count, since = pub.get_subscription_count(), time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - since < MATCH_QUIET_S:
        executor.spin_once(timeout_sec=0.05)
        if pub.get_subscription_count() != count:
            count, since = pub.get_subscription_count(), time.monotonic()


def topic_pub(args: argparse.Namespace) -> int:
    topic = _absolute(args.topic_name)
    times = 1 if args.once else args.times
    wait_n = args.wait_matching_subscriptions
    if wait_n is None:
        wait_n = 1 if times else 0
    from builtin_interfaces.msg import Time

    build_message(args.message_type, args.values, Time)  # every bad input fails here, before DDS starts
    with cli_node() as (node, executor):
        msg = build_message(args.message_type, args.values, lambda: node.get_clock().now().to_msg())
        pub = node.create_publisher(type(msg), topic, pub_qos(args))
        if wait_n:
            print(f"Waiting for at least {wait_n} matching subscription(s)...", flush=True)
            if not wait_until(executor, lambda: pub.get_subscription_count() >= wait_n, args.max_wait_time_secs):
                raise CliError(f"Timed out after {args.max_wait_time_secs:.0f} s waiting for {wait_n} matching "
                               f"subscription(s) on '{topic}' ({type_name(msg)}); {pub.get_subscription_count()} "
                               f"matched (check the topic name, its type and QoS)")
            _settle_matches(executor, pub)
        print("publisher: beginning loop", flush=True)
        count = 0
        next_at = time.monotonic()
        try:
            while times == 0 or count < times:
                due = next_at
                wait_until(executor, lambda due=due: time.monotonic() >= due, max(0.0, due - time.monotonic()) + 0.1)
                count += 1
                if args.print and count % args.print == 0:
                    print(f"publishing #{count}: {msg!r}\n", flush=True)
                pub.publish(msg)
                next_at += 1.0 / args.rate
        except KeyboardInterrupt:
            return 0
        wait_until(executor, lambda: False, args.keep_alive)  # let the last message reach the wire
    return 0
