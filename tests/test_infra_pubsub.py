"""A PrimitiveGoal goes through DDS and back, in-process, with a private context on localhost."""

from __future__ import annotations

import time
import uuid
from typing import Any

import pytest

pytestmark = pytest.mark.ros

WAIT_S = 10.0


def test_primitive_goal_pub_sub(ros_context: Any) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from qdp_interfaces.msg import PrimitiveGoal

    node = rclpy.create_node("qdp_infra_smoke", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    topic = f"qdp_infra_smoke_{uuid.uuid4().hex[:8]}"  # no crosstalk with other processes on the host
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    received: list[PrimitiveGoal] = []
    try:
        pub = node.create_publisher(PrimitiveGoal, topic, qos)
        node.create_subscription(PrimitiveGoal, topic, received.append, qos)
        sent = PrimitiveGoal(goal_id="smoke", primitive="dynamic", mid_speed_mps=0.2, pick_u=-1)
        sent.pick_world.z = 0.05
        published = False
        deadline = time.monotonic() + WAIT_S
        while not received and time.monotonic() < deadline:
            if not published and pub.get_subscription_count() > 0:
                pub.publish(sent)
                published = True
            executor.spin_once(timeout_sec=0.05)
        assert published, f"subscription not matched within {WAIT_S} s"
        assert received, f"message not received within {WAIT_S} s"
        assert received[0] == sent
    finally:
        executor.shutdown()
        node.destroy_node()
