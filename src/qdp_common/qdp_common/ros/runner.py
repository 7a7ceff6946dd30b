"""The `main()` of every qdp node: localhost DDS, init, spin, clean shutdown, errors as one clear line."""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable

from qdp_common.dds import ensure_localhost_dds

SPIN_PERIOD_S = 0.1
"""Longest a signal waits for the spin loop to notice it [s]."""
MAX_DRAIN_S = 10.0
"""Upper bound on a node's `drain_s` [s]."""
PUMP_BUDGET_S = 0.02
"""Longest a container's pump works between two executor turns [s] (services and timers wait that long)."""


def run_node(make_node: Callable[[], object], argv: list[str] | None = None, threads: int = 1,
             pump: Callable[[float], bool] | None = None) -> int:
    """Create the node with `make_node()` after `rclpy.init`, spin it until Ctrl-C / SIGTERM / shutdown.

    `make_node()` may return a list of nodes: they share one executor, in this process (a container).
    `pump(budget_s)`, if given, runs after every executor turn and may work for up to `budget_s` of wall time;
    it returns True while it has more to do (the next turn then does not wait). A container uses it to pass
    in-process messages between its nodes (qdp_bringup's arm_container).

    A node with a `drain_s` attribute keeps spinning that long (wall time) after Ctrl-C / SIGTERM before
    its `close()` (a second signal cuts that short), so that messages already sent to it are still handled
    (the recorder: the last goal's final status reaches the bag). The signals are handled here, not by
    rclpy, because rclpy's handler shuts the context down at once, after which nothing more is received.

    Returns the process exit code: 0 after a normal or signalled stop, 1 after an error in the node's
    set-up (a bad parameter, a missing file), whose message is printed to stderr.
    """
    ensure_localhost_dds()  # before rclpy.init: the middleware reads it when the context starts
    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    stop, hurry = threading.Event(), threading.Event()

    def on_signal(_sig: int, _frame: object) -> None:
        (hurry if stop.is_set() else stop).set()  # a second Ctrl-C ends the drain

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=sys.argv if argv is None else argv, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list = []
    try:
        made = make_node()
        nodes = list(made) if isinstance(made, (list, tuple)) else [made]
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        busy = False
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.0 if busy else SPIN_PERIOD_S)
            busy = pump is not None and pump(PUMP_BUDGET_S)
        drain_s = min(max((float(getattr(n, "drain_s", 0.0)) for n in nodes), default=0.0), MAX_DRAIN_S)
        deadline = time.monotonic() + drain_s
        while time.monotonic() < deadline and not hurry.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=min(SPIN_PERIOD_S, max(0.0, deadline - time.monotonic())))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 - a node that cannot start says why, in one line, and exits 1
        name = nodes[-1].get_name() if nodes else getattr(make_node, "__name__", "node")
        print(f"[{name}] FATAL: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        return 1
    finally:
        for node in reversed(nodes):
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return max((int(getattr(n, "exit_code", 0)) for n in nodes), default=0)
