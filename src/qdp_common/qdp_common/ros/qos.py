"""The graph's QoS profiles, one place: lockstep control, sensors, latched state, events."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

CONTROL = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
"""Joint states and torque commands: reliable (a lost message would stall the lockstep loop)."""
SENSOR = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
"""Images and cloth state: only the newest matters."""
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""State a late joiner needs at once: episode, camera pose."""
EVENTS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Events of the graph (decisions, Q-maps, diagnostics) and the readers of statuses that only need the recent
ones: a restarted node (policy, recorder) receives the recent history."""
GOALS = QoSProfile(depth=4096, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
"""The primitive_goal topic, publishers and readers: reliable, a history deeper than any flood one publisher can
send while primitives_node's executor is busy (a goal is a few hundred bytes; 4096 of them are ~1 MB), volatile
(a goal is meant for the node running when it is sent: a restarted primitives_node must not replay old ones)."""
STATUS = QoSProfile(depth=4096, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                    history=HistoryPolicy.KEEP_LAST)
"""The primitive_status topic's writer and the readers that must see every answer (bench, tests): reliable, as
deep as GOALS so that a flood's answers are all kept until every reader has them; transient local, so that a
client that joins late still gets the recent answers. A reader with EVENTS' depth (100) still matches it."""
