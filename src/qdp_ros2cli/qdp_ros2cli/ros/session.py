"""The command line's own node: localhost DDS, a hidden name, bounded discovery waits.

ros2cli asks its daemon what the graph holds; there is no daemon here, so each command discovers the graph
itself: `settle()` spins until the set of nodes and topics stops changing (0.3 s to about 4 s on this
machine), `wait_until()` until a condition holds; both bounded.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from qdp_common.ros.client import private_node

DISCOVERY_ENV = "QDP_ROS2CLI_DISCOVERY_S"
DISCOVERY_S = float(os.environ.get(DISCOVERY_ENV, "5.0"))
"""Longest a command waits for the graph to show what it needs [s] (discovery takes 0.3 s to about 4 s);
$QDP_ROS2CLI_DISCOVERY_S overrides it."""
QUIET_S = 1.5
"""The graph counts as discovered when nothing new appeared for this long [s]."""
MIN_SETTLE_S = 3.0
"""Shortest discovery of `topic list` / `node list` [s]: the first remote participants take about that long."""


@contextmanager
def cli_node(use_sim_time: bool = False) -> Iterator[tuple[Any, Any]]:
    """(node, executor) named like ros2cli's hidden nodes, in a private context on localhost DDS.

    Ctrl-C raises KeyboardInterrupt in the spin loop (rclpy's own handler is off: it would shut the context down
    before a recorder could close its bag)."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    with private_node(f"_ros2cli_{os.getpid()}", use_sim_time=use_sim_time, handle_signals=False) as pair:
        yield pair


def wait_until(executor: Any, cond: Callable[[], Any], timeout_s: float = DISCOVERY_S) -> Any:
    """Spin until cond() is truthy (returned) or `timeout_s` passed (cond()'s last value)."""
    deadline = time.monotonic() + timeout_s
    value = cond()
    while not value and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        value = cond()
    return value


def graph_snapshot(node: Any) -> tuple:
    """Nodes, and topics with their types and endpoint counts (endpoints of a known topic arrive one by one)."""
    topics = sorted((n, tuple(t)) for n, t in node.get_topic_names_and_types())
    return (tuple(sorted(node.get_node_names_and_namespaces())),
            tuple((n, t, node.count_publishers(n), node.count_subscribers(n)) for n, t in topics))


def settle(node: Any, executor: Any, timeout_s: float = DISCOVERY_S) -> None:
    """Spin until the graph (nodes, topics) has not changed for QUIET_S, at least MIN_SETTLE_S, at most timeout_s."""
    start = time.monotonic()
    last, changed = graph_snapshot(node), start
    while time.monotonic() - start < timeout_s:
        executor.spin_once(timeout_sec=0.05)
        now, snapshot = time.monotonic(), graph_snapshot(node)
        if snapshot != last:
            last, changed = snapshot, now
        elif now - changed >= QUIET_S and now - start >= MIN_SETTLE_S:
            return


def visible(name: str) -> bool:
    """False for hidden names (a segment starting with '_'), which ros2cli leaves out unless asked."""
    return not any(part.startswith("_") for part in name.split("/"))


def full_name(name: str, namespace: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


def topic_types(node: Any) -> dict[str, list[str]]:
    return {name: list(types) for name, types in node.get_topic_names_and_types()}


def find_node(node: Any, executor: Any, target: str, timeout_s: float = DISCOVERY_S) -> str:
    """The full name of node `target` ('/x' or 'x') once discovered; CliError "Node not found" otherwise."""
    from qdp_ros2cli.core.ament import CliError

    wanted = target if target.startswith("/") else f"/{target}"

    def found() -> bool:
        return wanted in {full_name(n, ns) for n, ns in node.get_node_names_and_namespaces()}

    if not wait_until(executor, found, timeout_s):
        names = sorted(full_name(n, ns) for n, ns in node.get_node_names_and_namespaces() if visible(n))
        raise CliError(f"Node not found: '{wanted}' (nodes: {', '.join(names) or 'none'})")
    return wanted


def call(executor: Any, client: Any, request: Any, timeout_s: float) -> Any:
    """The response of one service call, waiting at most `timeout_s` for the server and for the answer."""
    from qdp_ros2cli.core.ament import CliError

    if not wait_until(executor, client.service_is_ready, timeout_s):
        raise CliError(f"Service '{client.srv_name}' is not available (waited {timeout_s:.0f} s)")
    future = client.call_async(request)
    if not wait_until(executor, future.done, timeout_s):
        raise CliError(f"Service '{client.srv_name}' did not answer within {timeout_s:.0f} s")
    return future.result()
