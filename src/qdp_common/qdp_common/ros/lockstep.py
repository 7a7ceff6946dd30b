"""The lockstep port: what sim_node and primitives_node expose of their 1 kHz lockstep to a container that passes
its messages in memory (qdp_bringup's arm_container) instead of over DDS.

Each node publishes one lockstep topic (sim_node `control/joint_state`, primitives_node `control/torque_command`)
and subscribes to the other's. Its port names both topics, gives the callback that handles a message of the
topic it subscribes to, and `go_local(publisher)`: from then on the node publishes through `publisher` (anything
with `publish(msg)`), and its DDS publisher and subscription of the lockstep are gone, so no other process can
reach the loop. `offer()` publishes again what a newly connected peer needs first (sim_node: the current joint
state, when an episode runs; primitives_node: nothing).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol


class LockstepPublisher(Protocol):
    """Where a node publishes its lockstep topic after `go_local`."""

    def publish(self, msg: Any) -> None:
        """Send `msg` to the peer."""


@dataclass(frozen=True)
class LockstepPort:
    """One node's end of the lockstep (see the module docstring)."""

    out_topic: str
    """Resolved name of the lockstep topic the node publishes."""
    in_topic: str
    """Resolved name of the lockstep topic the node subscribes to."""
    receive: Callable[[Any], None]
    """Handles one message of `in_topic` (the node's subscription callback)."""
    go_local: Callable[[LockstepPublisher], None]
    """Publish `out_topic` through the given publisher from now on; the node's DDS lockstep endpoints are removed."""
    offer: Callable[[], None]
    """Publish again what a peer needs first (may publish nothing)."""
