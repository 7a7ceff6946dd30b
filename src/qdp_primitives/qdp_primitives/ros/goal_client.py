"""A goal client of primitives_node for scripts, tools, tests and benchmarks: it sends goals on `primitive_goal`
as policy_node does and collects the `primitive_status` and `episode` messages that answer them.

    from qdp_primitives.core.primitives import PrimitiveGoal
    from qdp_primitives.ros.goal_client import GoalClient

    with GoalClient("my_client") as client:
        client.send(PrimitiveGoal("pick_and_place", pick, place, lift_height_m=0.1, duration_s=10.0), "g1")
        status = client.result("g1", timeout_s=120.0)   # qdp_interfaces/PrimitiveStatus, final

The client is a node in a private context of this process (qdp_common.ros.client.private_node), on localhost DDS
and the environment's ROS_DOMAIN_ID. Every wait is bounded: a timeout raises TimeoutError naming what it waited
for.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from qdp_common.ros import qos
from qdp_common.ros.client import private_node
from qdp_interfaces.msg import EpisodeState, PrimitiveGoal, PrimitiveStatus
from qdp_primitives.ros.convert import FINAL_STATES, goal_msg

WAIT_S = 60.0
"""Default bound of a wait [s]."""


class GoalClient:
    """Sends goals on `primitive_goal` (qdp_primitives.ros.convert.goal_msg) and keeps every `primitive_status` and
    `episode` it receives. `alive`, called at every spin, may raise to end a wait early (a test's check that the
    processes it talks to still run). Close it, or use it as a context manager."""

    def __init__(self, name: str, alive: Callable[[], None] | None = None, goal_qos: Any = None,
                 status_qos: Any = None) -> None:
        self._context = private_node(name)
        self.node, self.executor = self._context.__enter__()
        self.alive = alive
        self.statuses: list[Any] = []
        self.episodes: list[Any] = []
        self.node.create_subscription(PrimitiveStatus, "primitive_status", self.statuses.append,
                                      qos.STATUS if status_qos is None else status_qos)
        self.node.create_subscription(EpisodeState, "episode", self.episodes.append, qos.LATCHED)
        self.pub = self.node.create_publisher(PrimitiveGoal, "primitive_goal",
                                              qos.GOALS if goal_qos is None else goal_qos)

    def spin(self, timeout_s: float = 0.05) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)
        if self.alive is not None:
            self.alive()

    def wait(self, cond: Callable[[], Any], what: str, timeout_s: float = WAIT_S) -> Any:
        """Spin until `cond()` is truthy and return it; TimeoutError after `timeout_s`."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.spin()
            value = cond()
            if value:
                return value
        raise TimeoutError(f"timed out after {timeout_s} s waiting for {what}")

    def send(self, goal: Any, goal_id: str, readers: int = 1, timeout_s: float = WAIT_S) -> None:
        """Publish `goal` (qdp_primitives.core.primitives.PrimitiveGoal) as `goal_id` once `readers` subscribers of
        the goal topic are matched (primitives_node, and a recorder where one runs)."""
        self.wait(lambda: self.pub.get_subscription_count() >= readers, f"{readers} reader(s) of primitive_goal",
                  timeout_s)
        self.pub.publish(goal_msg(goal, goal_id, 0))

    def status(self, goal_id: str, states: tuple[int, ...] = FINAL_STATES) -> Any:
        """The newest status of `goal_id` in one of `states` (default: final), or None."""
        return next((s for s in reversed(self.statuses) if s.goal_id == goal_id and s.state in states), None)

    def result(self, goal_id: str, timeout_s: float = WAIT_S) -> Any:
        """`goal_id`'s final status, waiting up to `timeout_s` for it."""
        return self.wait(lambda: self.status(goal_id), f"goal {goal_id}'s final status", timeout_s)

    def close(self) -> None:
        self._context.__exit__(None, None, None)

    def __enter__(self) -> GoalClient:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
