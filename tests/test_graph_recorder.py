"""recorder_node as a process over DDS: what was sent just before Ctrl-C still reaches the bag (the drain),
and a second Ctrl-C cuts the drain short."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import pytest

from graph_util import Proc, graph_env, spec, wait_for

pytestmark = pytest.mark.ros

BURST = 60
"""Fewer than the EVENTS depth (100): a longer burst loses its oldest by QoS, not by the recorder."""


def _recorder(tmp_path: Path, *params: str) -> tuple[Proc, Path]:
    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    bag = tmp_path / "bag"
    return Proc(spec("recorder_node", "qdp_bringup", ["recorder.yaml"], [f"bag_path:={bag}", *params]),
                tmp_path, env), bag


def test_statuses_sent_just_before_ctrl_c_are_in_the_bag(tmp_path: Path) -> None:
    from qdp_bringup.core.bag import open_reader
    from qdp_common.ros import qos
    from qdp_common.ros.client import private_node
    from qdp_interfaces.msg import PrimitiveStatus

    proc, bag = _recorder(tmp_path)
    try:
        with private_node("recorder_test_client") as (node, executor):
            pub = node.create_publisher(PrimitiveStatus, "primitive_status", qos.EVENTS)
            wait_for(lambda: executor.spin_once(timeout_sec=0.05), lambda: pub.get_subscription_count() >= 1,
                     60.0, "the recorder to subscribe")
            for i in range(BURST):
                pub.publish(PrimitiveStatus(goal_id=f"g{i}", state=PrimitiveStatus.SUCCEEDED))
            proc.popen.send_signal(signal.SIGINT)  # at once: most of the burst is still on its way
            assert proc.popen.wait(timeout=30) == 0, proc.output()[-2000:]
    finally:
        proc.stop()
    with open_reader([bag]) as reader:
        ids = [reader.deserialize(raw, c.msgtype).goal_id
               for c, _t, raw in reader.messages([c for c in reader.connections if c.topic == "/primitive_status"])]
    assert ids == [f"g{i}" for i in range(BURST)], proc.output()[-2000:]


def test_a_second_ctrl_c_ends_the_drain(tmp_path: Path) -> None:
    from qdp_bringup.core.bag import open_reader

    proc, bag = _recorder(tmp_path, "drain_s:=10.0")
    try:
        wait_for(lambda: None, lambda: "recording" in proc.output(), 60.0, "the recorder to start")
        proc.popen.send_signal(signal.SIGINT)
        with pytest.raises(subprocess.TimeoutExpired):
            proc.popen.wait(timeout=1.0)  # draining
        proc.popen.send_signal(signal.SIGINT)
        assert proc.popen.wait(timeout=5.0) == 0, proc.output()[-2000:]
    finally:
        proc.stop()
    with open_reader([bag]) as reader:
        assert reader.connections is not None  # closed properly: opens without a repair
