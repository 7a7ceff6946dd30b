"""The goal topic's contract over DDS: every goal primitives_node takes gets exactly one final status, at any
rate one publisher reaches; what DDS drops before the node takes it is counted on /diagnostics and logged; a
burst sent while a goal runs is answered busy, every goal of it."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from qdp_primitives.ros.goal_client import GoalClient

from graph_util import FINAL, Proc, graph_env, raise_if_dead, spec, wait_for

pytestmark = pytest.mark.ros

FLOOD = 500


class Client(GoalClient):
    """The goal client with primitives_node's diagnostics; `writer_depth` replaces the goal writer's QoS history."""

    def __init__(self, proc: Proc, writer_depth: int | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from qdp_common.ros import qos

        profile = None if writer_depth is None else QoSProfile(depth=writer_depth,
                                                                 reliability=ReliabilityPolicy.RELIABLE)
        super().__init__("goal_contract_client", lambda: raise_if_dead(proc), goal_qos=profile)
        self.diag: dict[str, str] = {}
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, qos.EVENTS)

    def _on_diag(self, msg: Any) -> None:
        for status in msg.status:
            if status.name == "primitives_node":
                self.diag = {kv.key: kv.value for kv in status.values}

    def count(self, key: str) -> int:
        return int(self.diag.get(key, -1))


def malformed(n: int, prefix: str) -> list:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import numpy as np
    from robustness import malformed_goals

    return malformed_goals(n, prefix, np.random.default_rng(0))


@pytest.fixture
def primitives_node(tmp_path: Path) -> Iterator[Proc]:
    """primitives_node alone: no robot, so every goal is answered REJECTED at once (the cheapest full answer)."""
    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    proc = Proc(spec("primitives_node", "qdp_primitives", ["primitives.yaml", "bringup.yaml"]), tmp_path, env)
    try:
        yield proc
    finally:
        proc.stop()


def test_a_flood_at_full_speed_gets_one_final_status_per_goal(primitives_node: Proc) -> None:
    client = Client(primitives_node)
    try:
        wait_for(client.spin, lambda: client.pub.get_subscription_count() >= 1 and client.diag, 60.0,
                 "primitives_node's goal reader and diagnostics")
        goals = malformed(FLOOD, "flood")
        for msg in goals:  # as fast as one publisher goes, without spinning
            client.pub.publish(msg)
        ids = {m.goal_id for m in goals}
        wait_for(client.spin, lambda: client.count("goals answered") >= FLOOD, 60.0, "every goal to be answered")
        wait_for(client.spin, lambda: len({s.goal_id for s in client.statuses if s.state in FINAL} & ids) == FLOOD,
                 30.0, "every final status to reach the client")
    finally:
        client.close()
    finals = [s for s in client.statuses if s.goal_id in ids]
    assert len(finals) == FLOOD  # exactly one status each: REJECTED, never ACCEPTED
    assert all(s.state == 1 and s.reason for s in finals)
    assert client.count("goals received") == FLOOD and client.count("goals lost by DDS") == 0


def test_goals_dropped_by_dds_are_counted_and_logged(primitives_node: Proc) -> None:
    # A writer of depth 1 that sends far more than the reader's 4096 before the node can take them: DDS must
    # drop some; each one is then either answered or counted as lost, and the loss is in the log.
    sent = 6_000
    client = Client(primitives_node, writer_depth=1)
    try:
        wait_for(client.spin, lambda: client.pub.get_subscription_count() >= 1 and client.diag, 60.0,
                 "primitives_node's goal reader and diagnostics")
        from qdp_interfaces.msg import PrimitiveGoal

        last = PrimitiveGoal(goal_id="last", primitive="fold")
        for i in range(sent - 1):
            client.pub.publish(PrimitiveGoal(goal_id=f"g{i}", primitive="fold"))
        client.pub.publish(last)
        wait_for(client.spin, lambda: any(s.goal_id == "last" for s in client.statuses), 120.0,
                 "the last goal's answer")
        # one diagnostics message that accounts for every goal sent and has answered every goal received (a
        # message published between a goal's receipt and its answer counts it received but not yet answered)
        wait_for(client.spin, lambda: (client.count("goals received") + client.count("goals lost by DDS") == sent
                                       and client.count("goals answered") == client.count("goals received")), 15.0,
                 "the diagnostics to account for every goal sent and answer every goal received")
    finally:
        client.close()
    lost = client.count("goals lost by DDS")
    assert client.count("goals answered") == client.count("goals received")
    assert ("dropped by DDS before this node took them" in primitives_node.output()) == (lost > 0)


@pytest.mark.slow
def test_a_burst_while_a_goal_runs_is_answered_busy_every_goal(tmp_path: Path) -> None:
    import sys

    from qdp_bringup.core.launch import arm_container_spec
    from qdp_common.paths import config_dir

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from robustness import valid_goal

    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    cfg = config_dir()
    proc = Proc(arm_container_spec((cfg / "sim.yaml", cfg / "primitives.yaml", cfg / "bringup.yaml"),
                                   ("physics.grid_per_edge:=8", "seed:=3")), tmp_path, env)
    client = Client(proc)
    try:
        wait_for(client.spin, lambda: client.pub.get_subscription_count() >= 1 and client.episodes, 120.0,
                 "arm_container's goal reader and the episode")
        client.pub.publish(valid_goal("valid"))
        wait_for(client.spin, lambda: any(s.goal_id == "valid" and s.state == 2 for s in client.statuses), 120.0,
                 "the valid goal to run")
        burst = malformed(200, "busy")
        for m in burst:
            m.primitive, m.mid_speed_mps = "dynamic", 0.5
        for msg in burst:  # while the lockstep keeps the executor busy
            client.pub.publish(msg)
        ids = {m.goal_id for m in burst}
        wait_for(client.spin, lambda: len({s.goal_id for s in client.statuses if s.state in FINAL} & ids) == len(ids),
                 120.0, "every goal of the burst to be answered")
        assert not any(s.goal_id in ids and s.state == 0 for s in client.statuses)  # none ACCEPTED
        busy = [s for s in client.statuses if s.goal_id in ids and s.reason.startswith("busy")]
        assert len(busy) == len(ids)  # the goals are well-formed: busy is the only answer they can get
        done = client.result("valid", 600.0)
        assert done.state == 3, done.reason
    finally:
        client.close()
        proc.stop()
