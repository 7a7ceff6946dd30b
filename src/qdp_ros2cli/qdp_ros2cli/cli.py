"""`ros2`: qdp's subset of ros2cli for the pip install, with ros2cli's command names, arguments, output and
exit codes (errors: one line on stderr, exit code 1, no traceback unless QDP_DEBUG=1; usage errors: argparse's,
exit code 2)."""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from qdp_ros2cli.core import ament
from qdp_ros2cli.core.ament import CliError

USE_OURS_ENV = "QDP_ROS2CLI"
"""Set to 1 to run qdp's `ros2` even where a real ros2cli is installed."""

DESCRIPTION = f"""\
qdp's `ros2`: the subset of the ROS 2 command line (ros2cli) that qdp's users need, for qdp's pip install,
where ros2cli, rosbag2 and launch cannot be installed. Built on rclpy and rosbags; installed only into the
qdp virtual environment (.venv/bin), never system-wide. Every command that starts DDS runs localhost-only.

Verbs: run, pkg {{list, executables}}, topic {{list, info, echo, hz, pub}}, node list, interface {{list, show}},
param {{list, get, set, describe}}, action send_goal, service call, bag {{record, info, play}}. See docs/ros2_cli.md.

On a full ROS 2 Jazzy install use the real ros2cli (apt install ros-jazzy-ros2cli ...): where one is found
(another `ros2` on PATH or in an AMENT_PREFIX_PATH entry's bin/), this command hands over to it; set
{USE_OURS_ENV}=1 to use qdp's subset anyway."""


def real_ros2(env: dict[str, str] | os._Environ = os.environ) -> Path | None:
    """A `ros2` other than this one: on PATH, or in bin/ of an AMENT_PREFIX_PATH entry (not this venv)."""
    ours = {Path(sys.argv[0]).resolve(), (Path(sys.prefix) / "bin" / "ros2").resolve()}
    dirs = [Path(p) for p in env.get("PATH", "").split(os.pathsep) if p]
    dirs += [Path(p) / "bin" for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for directory in dirs:
        candidate = directory / "ros2"
        if candidate.is_file() and os.access(candidate, os.X_OK) and candidate.resolve() not in ours \
                and Path(sys.prefix).resolve() not in candidate.resolve().parents:
            return candidate
    return None


def run_verb(args: argparse.Namespace) -> int:
    path = ament.resolve_executable(args.package_name, args.executable_name)
    # deferred: `ros2 --help` and the verbs that start no DDS import nothing of qdp's ROS side
    from qdp_common.dds import ensure_localhost_dds

    env = dict(os.environ)
    ensure_localhost_dds(env)
    cmd = [*shlex.split(args.prefix or ""), str(path), *args.argv]
    proc = subprocess.Popen(cmd, env=env)
    while True:
        try:
            code = proc.wait()
            break
        except KeyboardInterrupt:
            proc.send_signal(signal.SIGINT)  # the child got it too (same terminal); make sure, then wait for it
    if code < 0 and -code in signal.valid_signals():
        print(signal.strsignal(-code), file=sys.stderr)
    return code


def pkg_list(_args: argparse.Namespace) -> int:
    print("\n".join(ament.packages()))
    return 0


def pkg_executables(args: argparse.Namespace) -> int:
    names = [args.package_name] if args.package_name else list(ament.packages())
    lines = []
    for package in names:
        lib = ament.package_prefix(package) / "lib" / package
        lines += [f"{package} {p if args.full_path else p.relative_to(lib)}" for p in ament.executables(package)]
    if lines:
        print("\n".join(sorted(lines)))
    return 0


def interface_list(_args: argparse.Namespace) -> int:
    titles = {"msg": "Messages", "srv": "Services", "action": "Actions"}
    for kind, names in ament.interfaces().items():
        print(f"{titles[kind]}:")
        for name in names:
            print(f"    {name}")
    return 0


def interface_show(args: argparse.Namespace) -> int:
    from qdp_ros2cli.core.interface import show

    print(show(args.type, args.all_comments, args.no_comments))
    return 0


def _lazy(module: str, name: str) -> Callable[[argparse.Namespace], int]:
    """A verb whose module (rclpy and all) is imported only when it runs."""
    def verb(args: argparse.Namespace) -> int:
        import importlib

        return getattr(importlib.import_module(f"qdp_ros2cli.ros.{module}"), name)(args)

    return verb


def _positive_float(text: str) -> float:
    value = float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text} is not positive")
    return value


def _nonnegative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} is negative")
    return value


def _verbs(parent: argparse.ArgumentParser, dest: str) -> argparse._SubParsersAction:
    sub = parent.add_subparsers(dest=dest, metavar="VERB")
    sub.required = True
    return sub


def _add_run_pkg(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser("run", help="Run a package specific executable")
    run.add_argument("--prefix", help="Prefix command, which should go before the executable "
                                      "(e.g. --prefix 'gdb -ex run --args'); give it before the package name")
    run.add_argument("package_name")
    run.add_argument("executable_name")
    run.add_argument("argv", nargs=argparse.REMAINDER, help="Pass arbitrary arguments to the executable")
    run.set_defaults(func=run_verb)
    pkg = _verbs(sub.add_parser("pkg", help="Various package related sub-commands"), "verb")
    pkg.add_parser("list", help="Output a list of available packages").set_defaults(func=pkg_list)
    exe = pkg.add_parser("executables", help="Output a list of package specific executables")
    exe.add_argument("package_name", nargs="?")
    exe.add_argument("--full-path", action="store_true", help="Output the full path of the executables")
    exe.set_defaults(func=pkg_executables)


def _add_topic(sub: argparse._SubParsersAction) -> None:
    topic = _verbs(sub.add_parser("topic", help="Various topic related sub-commands"), "verb")
    lst = topic.add_parser("list", help="Output a list of available topics")
    lst.add_argument("-t", "--show-types", action="store_true", help="Additionally show the topic type")
    lst.add_argument("--include-hidden-topics", action="store_true")
    lst.set_defaults(func=_lazy("topic", "topic_list"))
    info = topic.add_parser("info", help="Print information about a topic")
    info.add_argument("topic_name")
    info.add_argument("-v", "--verbose", action="store_true", help="Print the endpoints' node, GID and QoS")
    info.set_defaults(func=_lazy("topic", "topic_info"))
    echo = topic.add_parser("echo", help="Output messages from a topic")
    echo.add_argument("topic_name")
    echo.add_argument("message_type", nargs="?", help="e.g. qdp_interfaces/msg/PrimitiveStatus (default: the topic's)")
    echo.add_argument("--once", action="store_true", help="Print the first message received and then exit")
    echo.add_argument("--no-arr", action="store_true", help="Don't print array fields of messages")
    echo.add_argument("--field", help="Echo a selected field of a message, e.g. 'status.reason'")
    echo.add_argument("--flow-style", action="store_true", help="Print collections in the block style")
    echo.add_argument("-f", "--full-length", action="store_true", help="Don't truncate arrays, bytes and strings")
    echo.add_argument("-l", "--truncate-length", type=_nonnegative_int, default=128,
                      help="The length to truncate arrays, bytes and strings to (default: 128)")
    echo.add_argument("--qos-reliability", choices=["reliable", "best_effort"],
                      help="Subscribe with this reliability (default: what every publisher offers)")
    echo.add_argument("--qos-durability", choices=["volatile", "transient_local"],
                      help="Subscribe with this durability (default: what every publisher offers)")
    echo.set_defaults(func=_lazy("topic", "topic_echo"))
    hz = topic.add_parser("hz", help="Print the average publishing rate to screen")
    hz.add_argument("topic_name")
    hz.add_argument("message_type", nargs="?")
    hz.add_argument("-w", "--window", type=_nonnegative_int, default=10000, help="window size, in # of messages")
    hz.set_defaults(func=_lazy("topic", "topic_hz"))
    pub = topic.add_parser("pub", help="Publish a message to a topic")
    pub.add_argument("topic_name")
    pub.add_argument("message_type", help="e.g. qdp_interfaces/msg/PrimitiveGoal")
    pub.add_argument("values", nargs="?", default="{}", help="Values to fill the message with in YAML format")
    pub.add_argument("-r", "--rate", type=_positive_float, default=1.0, help="Publishing rate in Hz (default: 1)")
    pub.add_argument("-p", "--print", type=int, default=1, help="Only print every N-th published message (default: 1)")
    once = pub.add_mutually_exclusive_group()
    once.add_argument("-1", "--once", action="store_true", help="Publish one message and exit")
    once.add_argument("-t", "--times", type=_nonnegative_int, default=0, help="Publish this number of times and exit")
    pub.add_argument("-w", "--wait-matching-subscriptions", type=_nonnegative_int, default=None,
                     help="Wait until finding this many matching subscriptions (default: 1 with --once / --times, "
                          "else 0)")
    pub.add_argument("--max-wait-time-secs", type=_positive_float, default=30.0,
                     help="Longest wait for the matching subscriptions, in seconds (default: 30)")
    pub.add_argument("--keep-alive", type=float, default=0.1,
                     help="Keep the publisher alive N s after the last message")
    pub.add_argument("--qos-reliability", choices=["reliable", "best_effort"], default="reliable")
    pub.add_argument("--qos-durability", choices=["volatile", "transient_local"], default="volatile")
    pub.add_argument("--qos-depth", type=_nonnegative_int, default=10)
    pub.set_defaults(func=_lazy("topic", "topic_pub"))


def _add_graph(sub: argparse._SubParsersAction) -> None:
    node = _verbs(sub.add_parser("node", help="Various node related sub-commands"), "verb")
    lst = node.add_parser("list", help="Output a list of available nodes")
    lst.add_argument("-a", "--all", action="store_true", help="Display all nodes even hidden ones")
    lst.set_defaults(func=_lazy("graph", "node_list"))
    iface = _verbs(sub.add_parser("interface", help="Show information about ROS interfaces"), "verb")
    iface.add_parser("list", help="List all interface types available").set_defaults(func=interface_list)
    show = iface.add_parser("show", help="Output the interface definition")
    show.add_argument("type", help="e.g. qdp_interfaces/action/ExecutePrimitive")
    show.add_argument("--all-comments", action="store_true", help="Show the comments of nested types too")
    show.add_argument("--no-comments", action="store_true", help="Show no comments or whitespace")
    show.set_defaults(func=interface_show)
    param = _verbs(sub.add_parser("param", help="Various param related sub-commands"), "verb")
    plist = param.add_parser("list", help="Output a list of available parameters")
    plist.add_argument("node_name")
    plist.set_defaults(func=_lazy("graph", "param_list"))
    get = param.add_parser("get", help="Get parameter")
    get.add_argument("node_name")
    get.add_argument("parameter_name")
    get.add_argument("--hide-type", action="store_true", help="Hide the type information")
    get.set_defaults(func=_lazy("graph", "param_get"))
    pset = param.add_parser("set", help="Set parameter")
    pset.add_argument("node_name")
    pset.add_argument("parameter_name")
    pset.add_argument("value", help="Value of the parameter (YAML: 0.5, true, '[1, 2]', text)")
    pset.set_defaults(func=_lazy("graph", "param_set"))
    describe = param.add_parser("describe", help="Show descriptive information about declared parameters")
    describe.add_argument("node_name")
    describe.add_argument("parameter_names", nargs="+", help="Names of the parameters")
    describe.set_defaults(func=_lazy("graph", "param_describe"))


def _add_calls(sub: argparse._SubParsersAction) -> None:
    action = _verbs(sub.add_parser("action", help="Various action related sub-commands"), "verb")
    goal = action.add_parser("send_goal", help="Send an action goal")
    goal.add_argument("action_name", help="e.g. /execute_primitive")
    goal.add_argument("action_type", help="e.g. qdp_interfaces/action/ExecutePrimitive")
    goal.add_argument("goal", help="Goal request values in YAML format")
    goal.add_argument("-f", "--feedback", action="store_true", help="Echo feedback messages for the goal")
    goal.add_argument("--timeout", type=_positive_float, default=30.0,
                      help="Longest wait for the action server and its answer to the goal, in seconds (default: 30)")
    goal.set_defaults(func=_lazy("call", "action_send_goal"))
    service = _verbs(sub.add_parser("service", help="Various service related sub-commands"), "verb")
    srv = service.add_parser("call", help="Call a service")
    srv.add_argument("service_name", help="e.g. /reset_episode")
    srv.add_argument("service_type", help="e.g. qdp_interfaces/srv/ResetEpisode")
    srv.add_argument("values", nargs="?", default="{}", help="Values to fill the request with in YAML format")
    srv.add_argument("--timeout", type=_positive_float, default=60.0,
                     help="Longest wait for the service and its response, in seconds (default: 60)")
    srv.set_defaults(func=_lazy("call", "service_call"))


def _add_bag(sub: argparse._SubParsersAction) -> None:
    bag = _verbs(sub.add_parser("bag", help="Various rosbag related sub-commands"), "verb")
    record = bag.add_parser("record", help="Record ROS data to a bag")
    record.add_argument("topics", nargs="*", help="Topics to record")
    record.add_argument("-a", "--all", action="store_true", help="Record all topics (hidden ones excluded)")
    record.add_argument("-o", "--output", help="Destination of the bag (default: rosbag2_YYYY_MM_DD-HH_MM_SS)")
    record.add_argument("-s", "--storage", choices=["mcap", "sqlite3"], default="mcap", help="Storage (default: mcap)")
    record.add_argument("--use-sim-time", action="store_true", help="Stamp messages with /clock's time")
    record.set_defaults(func=_lazy("bag", "bag_record"))
    info = bag.add_parser("info", help="Print information about a bag to the screen")
    info.add_argument("bag_path")
    info.set_defaults(func=_lazy("bag", "bag_info"))
    play = bag.add_parser("play", help="Play back ROS data from a bag")
    play.add_argument("bag_path")
    play.add_argument("-r", "--rate", type=float, default=1.0, help="Rate at which to play back messages")
    play.add_argument("--clock", type=float, nargs="?", const=40.0, default=None,
                      help="Publish /clock at this frequency in Hz (default 40 when given without a value)")
    play.add_argument("--topics", nargs="+", default=[], help="Topics to replay (default: all)")
    play.add_argument("-d", "--delay", type=float, default=0.0, help="Sleep this long before playing [s]")
    play.set_defaults(func=_lazy("bag", "bag_play"))


def parser() -> argparse.ArgumentParser:
    root = argparse.ArgumentParser(prog="ros2", description=DESCRIPTION,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = _verbs(root, "command")
    for add in (_add_run_pkg, _add_topic, _add_graph, _add_calls, _add_bag):
        add(sub)
    return root


def main(argv: list[str] | None = None) -> int:
    """Entry point of `ros2`."""
    argv = sys.argv[1:] if argv is None else argv
    real = real_ros2() if os.environ.get(USE_OURS_ENV) != "1" else None
    if real is not None and argv[:1] not in (["-h"], ["--help"]):
        print(f"[qdp ros2] a real ros2cli is installed: running {real} (set {USE_OURS_ENV}=1 for qdp's subset)",
              file=sys.stderr)
        os.execv(str(real), [str(real), *argv])
    args = parser().parse_args(argv)
    # deferred: parsing (and a handed-over real ros2cli) must not need the bag and DDS modules
    from qdp_bringup.core.bag import BagError
    from qdp_common.cli import debug, one_line
    from qdp_common.dds import DdsEnvironmentError

    # Ctrl-C (SIGINT) raises KeyboardInterrupt in every verb, also where this process was started with SIGINT
    # ignored, as a non-interactive shell starts a background job: `ros2 run` passes it on to its executable
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        code = args.func(args)
        sys.stdout.flush()  # a reader that went away shows here, not as a traceback at exit
        return code
    except (CliError, BagError, DdsEnvironmentError) as exc:
        print(one_line(exc), file=sys.stderr)
        return 1
    except BrokenPipeError:
        # `ros2 topic echo /x | head -3`: the reader closed the pipe; end quietly with the code of a process
        # killed by SIGPIPE, as a coreutils tool in a pipeline does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # the exit's own flush must not fail again
        return 128 + signal.SIGPIPE
    except (ValueError, RuntimeError, OSError) as exc:
        # as ros2cli's main returns str(e) for these: one line, exit code 1 (QDP_DEBUG=1 keeps the traceback)
        if debug():
            raise
        print(one_line(exc), file=sys.stderr)
        return 1
    except Exception as exc:  # a bug still ends in one line
        if debug():
            raise
        print(one_line(f"{type(exc).__name__}: {exc} (an unexpected error; QDP_DEBUG=1 shows the traceback)"),
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    sys.exit(main())
