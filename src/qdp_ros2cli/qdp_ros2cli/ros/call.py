"""`ros2 action send_goal` and `ros2 service call`, printing what ros2cli prints."""

from __future__ import annotations

import argparse
import time
from typing import Any

from qdp_ros2cli.core.ament import CliError
from qdp_ros2cli.core.fields import interface_class, parse_yaml, set_fields, to_yaml
from qdp_ros2cli.ros.session import call, cli_node, wait_until

STATUS_NAMES = {0: "UNKNOWN", 1: "ACCEPTED", 2: "EXECUTING", 3: "CANCELING", 4: "SUCCEEDED", 5: "CANCELED",
                6: "ABORTED"}
"""action_msgs/msg/GoalStatus values as `ros2 action send_goal` names them."""


def _absolute(name: str) -> str:
    return name if name.startswith("/") else f"/{name}"


def _filled(cls: type, text: str, now: Any) -> Any:
    msg = cls()
    set_fields(msg, parse_yaml(text), now)
    return msg


def _indented(msg: Any) -> str:
    return to_yaml(msg).rstrip("\n")


def action_send_goal(args: argparse.Namespace) -> int:
    from builtin_interfaces.msg import Time

    action_type = interface_class(args.action_type, "action")
    _filled(action_type.Goal, args.goal, Time)  # every bad input fails here, before DDS starts
    from rclpy.action import ActionClient

    with cli_node() as (node, executor):
        goal = _filled(action_type.Goal, args.goal, lambda: node.get_clock().now().to_msg())
        client = ActionClient(node, action_type, _absolute(args.action_name))
        print("Waiting for an action server to become available...", flush=True)
        if not wait_until(executor, client.server_is_ready, args.timeout):
            raise CliError(f"Action server '{_absolute(args.action_name)}' is not available "
                           f"(waited {args.timeout:.0f} s; see `ros2 node list`)")
        print(f"Sending goal:\n     {_indented(goal)}\n", flush=True)

        def on_feedback(message: Any) -> None:
            print(f"Feedback:\n    {_indented(message.feedback)}\n", flush=True)

        sent = client.send_goal_async(goal, feedback_callback=on_feedback if args.feedback else None)
        if not wait_until(executor, sent.done, args.timeout):
            raise CliError(f"The action server did not answer the goal within {args.timeout:.0f} s")
        handle = sent.result()
        if not handle.accepted:
            print("Goal was rejected.", flush=True)
            return 0  # as ros2cli: the server's answer, not a usage error
        print(f"Goal accepted with ID: {bytes(handle.goal_id.uuid).hex()}\n", flush=True)
        result = handle.get_result_async()
        try:
            while not result.done():
                executor.spin_once(timeout_sec=0.1)
        except KeyboardInterrupt:
            cancel = handle.cancel_goal_async()
            wait_until(executor, cancel.done, 5.0)
            print("Goal canceled.", flush=True)
            return 0
        answer = result.result()
        print(f"Result:\n    {_indented(answer.result)}\n", flush=True)
        print(f"Goal finished with status: {STATUS_NAMES.get(answer.status, 'UNKNOWN')}", flush=True)
    return 0


def service_call(args: argparse.Namespace) -> int:
    from builtin_interfaces.msg import Time

    srv_type = interface_class(args.service_type, "srv")
    _filled(srv_type.Request, args.values, Time)  # every bad input fails here, before DDS starts
    with cli_node() as (node, executor):
        request = _filled(srv_type.Request, args.values, lambda: node.get_clock().now().to_msg())
        client = node.create_client(srv_type, _absolute(args.service_name))
        print("waiting for service to become available...", flush=True)
        if not wait_until(executor, client.service_is_ready, args.timeout):
            raise CliError(f"Service '{_absolute(args.service_name)}' is not available (waited {args.timeout:.0f} s)")
        start = time.monotonic()
        print(f"requester: making request: {request!r}\n", flush=True)
        response = call(executor, client, request, max(1.0, args.timeout - (time.monotonic() - start)))
        print(f"response:\n{response!r}\n", flush=True)
    return 0
