"""A node in its own ROS context for tools, tests and benchmarks that talk to the graph."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from qdp_common.dds import ensure_localhost_dds


@contextmanager
def private_node(name: str, use_sim_time: bool = False,
                 handle_signals: bool = True) -> Iterator[tuple[object, object]]:
    """(node, executor) in a private, initialised context on localhost DDS; all shut down on exit.

    `handle_signals=False` leaves Ctrl-C to Python (a KeyboardInterrupt in the spin loop) instead of rclpy's
    handler, which shuts the context down at once."""
    ensure_localhost_dds()
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(context=context, signal_handler_options=None if handle_signals else SignalHandlerOptions.NO)
    overrides = [Parameter("use_sim_time", value=True)] if use_sim_time else []
    node = rclpy.create_node(name, context=context, parameter_overrides=overrides)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
