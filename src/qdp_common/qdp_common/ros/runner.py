"""The `main()` of every qdp node: localhost DDS, init, spin, clean shutdown, errors as one clear line.

A node follows qdp's command-line contract (qdp_common.cli): a ROS argument rcl cannot parse, a --params-file that
is missing or not YAML, an argument that is not a ROS one, an unknown parameter or a value out of its range is
refused before the node does any work, in one line `NODE: error: ...` naming it, exit code 2; a failure after that
(at start-up or while spinning) is one line and exit code 1. QDP_DEBUG=1 keeps the traceback; QDP_CHECK_ONLY=1
stops a node once its parameters are checked (qdp_common.ros.params.parameters_checked), exit code 0.
"""

from __future__ import annotations

import re
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from qdp_common import cli
from qdp_common.dds import ensure_localhost_dds

SPIN_PERIOD_S = 0.1
"""Longest a signal waits for the spin loop to notice it [s]."""
MAX_DRAIN_S = 10.0
"""Upper bound on a node's `drain_s` [s]."""
PUMP_BUDGET_S = 0.02
"""Longest a container's pump works between two executor turns [s] (services and timers wait that long)."""
ROS_ARGS = "--ros-args followed by -p NAME:=VALUE, --params-file FILE, -r FROM:=TO or --log-level LEVEL"


class NodeUsageError(cli.CommandError):
    """A node's parameters or arguments are wrong (exit code 2); the message names the parameter, what it was and
    what is allowed."""

    exit_code = cli.USAGE_EXIT


def _ros_tokens(argv: list[str]) -> list[str]:
    """The tokens of `argv` (argv[0] the program) inside `--ros-args ... [--]` sections."""
    tokens, inside = [], False
    for token in argv[1:]:
        if token == "--ros-args":
            inside = True
        elif token == "--" and inside:
            inside = False
        elif inside:
            tokens.append(token)
    return tokens


def _params_file(text: str) -> Path:
    """type= of a --params-file: a readable file that parses as YAML (rcl checks the layout)."""
    import yaml

    path = cli.readable_file(text)
    try:
        yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise cli.Refused(text, "a ROS parameters YAML (NODE: ros__parameters: {...})",
                          f"not valid YAML: {cli.one_line(exc)}") from exc
    return path


def node_arguments(argv: list[str]) -> list[str]:
    """The arguments of `argv` (argv[0] the program) that are not ROS arguments, once the ROS ones are checked:
    each --params-file a readable YAML file, the rest as rcl parses them (UsageError names what is wrong)."""
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.utilities import remove_ros_args

    tokens = _ros_tokens(argv)
    for i, token in enumerate(tokens[:-1]):
        if token == "--params-file":
            cli.apply("--params-file", _params_file, tokens[i + 1])
    try:
        return remove_ros_args(argv)[1:]
    except rclpy_implementation.RCLInvalidROSArgsError as exc:  # "Couldn't parse ... 'RULE'. Error: WHY, at FILE:LINE"
        text = re.sub(r", at \S+:\d+", "", str(exc)).removeprefix("Failed to parse ROS arguments: ")
        rule = re.search(r"'(--?[^']*)'", text)  # the rule or file quoted, as typed
        raise cli.UsageError("--ros-args", rule.group(1) if rule else " ".join(tokens), ROS_ARGS, text) from exc


def _node_parser(prog: str) -> cli.ArgumentParser:
    return cli.ArgumentParser(prog=prog, usage=f"{prog} [--ros-args -p NAME:=VALUE ... --params-file FILE ...]",
                              description=f"The {prog} ROS node. Its parameters: `ros2 param describe {prog} NAME` "
                                          "while it runs, or its config YAML under config/.")


def run_node(make_node: Callable[[], object], argv: list[str] | None = None, threads: int = 1,
             pump: Callable[[float], bool] | None = None, prog: str | None = None,
             own_arguments: bool = False, pump_budget_s: float = PUMP_BUDGET_S) -> int:
    """Create the node with `make_node()` after `rclpy.init`, spin it until Ctrl-C / SIGTERM / shutdown.

    `argv` is the command line as in sys.argv (its default), argv[0] the program; `prog` (default argv[0]'s
    name) names the node in its error lines. Arguments other than ROS ones are refused (`--help` answers), unless
    `own_arguments`: the caller has parsed them (a container's per-node options).

    `make_node()` may return a list of nodes: they share one executor, in this process (a container).
    `pump(budget_s)`, if given, runs after every executor turn and may work for up to `budget_s` (`pump_budget_s`)
    of wall time;
    it returns True while it has more to do (the next turn then does not wait). A container uses it to pass
    in-process messages between its nodes (qdp_bringup's arm_container).

    A node with a `drain_s` attribute keeps spinning that long (wall time) after Ctrl-C / SIGTERM before
    its `close()` (a second signal cuts that short), so that messages already sent to it are still handled
    (the recorder: the last goal's final status reaches the bag). The signals are handled here, not by
    rclpy, because rclpy's handler shuts the context down at once, after which nothing more is received.

    Returns the process exit code: 0 after a normal or signalled stop (or, under QDP_CHECK_ONLY=1, once the
    parameters are checked), 2 after a refused argument or parameter, 1 after a failure at start-up or while
    spinning; each error is one line on stderr (the module's docstring).
    """
    argv = list(sys.argv if argv is None else argv)
    prog = prog or (Path(argv[0]).name if argv else "node")

    @cli.entry_point(prog)
    def main(_argv: list[str] | None) -> int:
        others = node_arguments(argv)
        if not own_arguments:
            _node_parser(prog).parse_args(others)
        return _spin(make_node, argv, threads, pump, prog, pump_budget_s)

    return main(argv)


def _spin(make_node: Callable[[], object], argv: list[str], threads: int, pump: Callable[[float], bool] | None,
          prog: str, pump_budget_s: float = PUMP_BUDGET_S) -> int:
    ensure_localhost_dds()  # before rclpy.init: the middleware reads it when the context starts
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from qdp_common.ros.params import ParametersChecked

    stop, hurry = threading.Event(), threading.Event()

    def on_signal(_sig: int, _frame: object) -> None:
        (hurry if stop.is_set() else stop).set()  # a second Ctrl-C ends the drain

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    nodes: list = []
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        try:
            made = make_node()
        except ParametersChecked:
            return cli.checked(prog)
        except (ValueError, ParameterException) as exc:  # ConfigError: a parameter, or a file one names
            raise NodeUsageError(cli.one_line(exc)) from exc
        except cli.CommandError:
            raise
        except Exception as exc:  # a node that cannot start says why, in one line, and exits 1
            raise cli.RunError(f"{type(exc).__name__}: {exc}") from exc
        nodes = list(made) if isinstance(made, (list, tuple)) else [made]
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        busy = False
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.0 if busy else SPIN_PERIOD_S)
            busy = pump is not None and pump(pump_budget_s)
        drain_s = min(max((float(getattr(n, "drain_s", 0.0)) for n in nodes), default=0.0), MAX_DRAIN_S)
        deadline = time.monotonic() + drain_s
        while time.monotonic() < deadline and not hurry.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=min(SPIN_PERIOD_S, max(0.0, deadline - time.monotonic())))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except cli.CommandError:
        raise
    except Exception as exc:
        raise cli.RunError(f"{type(exc).__name__}: {exc}") from exc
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
