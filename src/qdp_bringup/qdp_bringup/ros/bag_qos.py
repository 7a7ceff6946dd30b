"""rclpy QoS profiles <-> the QoS records of rosbag2 metadata (rosbags' Qos): what a bag stores of how a
topic was published, and what a player publishes it with again."""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

DEFAULT_DEPTH = 10
"""History depth of a replayed topic whose bag gives none (rosbag2's default)."""
_INFINITE_NS = 0x7FFFFFFFFFFFFFFF


def _time(duration: Duration) -> QosTime:
    ns = duration.nanoseconds
    if ns <= 0 or ns >= _INFINITE_NS:  # rosbag2 writes rmw's "infinite" as sec/nsec 0x7FFFFFFF... too
        return QosTime(0, 0)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """The rosbags record of an rclpy profile."""
    return Qos(QosHistory(int(profile.history)), profile.depth, QosReliability(int(profile.reliability)),
               QosDurability(int(profile.durability)), _time(profile.deadline), _time(profile.lifespan),
               QosLiveliness(int(profile.liveliness)), _time(profile.liveliness_lease_duration),
               profile.avoid_ros_namespace_conventions)


def from_bag_qos(profiles: list[Qos]) -> QoSProfile:
    """The profile to replay a topic with: its recorded publishers' reliability and durability where they all
    agree (as rosbag2's player adapts), reliable and volatile where the bag holds none, depth at least 10."""
    reliability = ReliabilityPolicy.RELIABLE
    durability = DurabilityPolicy.VOLATILE
    depth = max([DEFAULT_DEPTH, *(p.depth for p in profiles)])
    if profiles:
        if all(p.reliability == QosReliability.BEST_EFFORT for p in profiles):
            reliability = ReliabilityPolicy.BEST_EFFORT
        if all(p.durability == QosDurability.TRANSIENT_LOCAL for p in profiles):
            durability = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability, durability=durability,
                      liveliness=LivelinessPolicy.AUTOMATIC)


def offered_profiles(endpoints: list) -> list[Qos]:
    """The rosbags records of the QoS of a topic's publishers (`node.get_publishers_info_by_topic`)."""
    return [to_bag_qos(info.qos_profile) for info in endpoints]
