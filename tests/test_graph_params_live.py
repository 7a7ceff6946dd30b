"""Live and read-only parameters of a running node, through qdp's `ros2 param`: a set of a live one changes what
the node does at its safe point (the recorder's period, at its next checkpoint), a read-only or out-of-range one is
refused as ros2cli refuses it (the reason on stderr, exit code 0) and the old value kept, and `describe` prints
read-only and ranges in ros2cli's layout."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import test_graph_policy
from ros2cli_util import ros2

from graph_util import Proc, graph_env, spec, wait_for

TIMEOUT_S = test_graph_policy.TIMEOUT_S
LOADED_S = 180.0
"""Longest a `ros2 param set` may take beside the whole graph on a loaded machine [s]."""

pytestmark = pytest.mark.ros

BURST = 50
"""Joint states sent after the period is set to 0, 10 ms of sim time apart (fewer than the recorder's queue)."""


def _send(executor, pub, start_s: float, count: int, step_s: float) -> None:
    """`count` joint states stamped from `start_s` on, `step_s` of sim time apart, about 5 ms of wall time apart."""
    import time

    from sensor_msgs.msg import JointState

    from qdp_common.ros.convert import time_from_ns

    for i in range(count):
        msg = JointState(name=["j"], position=[0.0])
        msg.header.stamp = time_from_ns(round((start_s + step_s * i) * 1e9))
        pub.publish(msg)
        executor.spin_once(timeout_sec=0.0)
        time.sleep(0.005)


def test_recorder_period_is_live_and_the_rest_read_only(tmp_path: Path) -> None:
    from sensor_msgs.msg import JointState

    from qdp_bringup.core.bag import open_reader
    from qdp_common.ros import qos
    from qdp_common.ros.client import private_node

    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    bag = tmp_path / "bag"
    proc = Proc(spec("recorder_node", "qdp_bringup", ["recorder.yaml"],
                     [f"bag_path:={bag}", "topics:=[joint_states]", "joint_state_period_s:=1.0",
                      "checkpoint_period_s:=0.2"]), tmp_path, env)
    try:
        with private_node("params_live_client") as (node, executor):
            pub = node.create_publisher(JointState, "joint_states", qos.SENSOR)
            wait_for(lambda: executor.spin_once(timeout_sec=0.05), lambda: pub.get_subscription_count() >= 1,
                     60.0, "the recorder to subscribe")
            # 2 s of wall time within the first second of sim time (the reader may match a while after the writer);
            # at 1 s per kept joint state: one of them
            _send(executor, pub, 0.0, 400, 0.002)

            done = ros2("param", "set", "/recorder_node", "joint_state_period_s", "0.0")
            assert (done.returncode, done.stdout, done.stderr) == (0, "Set parameter successful\n", ""), done
            wait_for(lambda: executor.spin_once(timeout_sec=0.05),
                     lambda: "parameters in force: joint_state_period_s 1.0 -> 0.0" in proc.output(), 60.0,
                     "the new period at the recorder's next checkpoint")
            _send(executor, pub, 1.0, BURST, 0.01)  # at 0 s: every one

            read_only = ros2("param", "set", "/recorder_node", "bag_path", str(tmp_path / "other"))
            assert (read_only.returncode, read_only.stdout) == (0, ""), read_only
            assert read_only.stderr == "Setting parameter failed: Trying to set a read-only parameter: bag_path.\n"
            too_long = ros2("param", "set", "/recorder_node", "image_period_s", "99")
            assert too_long.returncode == 0 and too_long.stderr.startswith("Setting parameter failed: "), too_long
            assert "Parameter image_period_s out of range Min: 0.0, Max: 60.0" in too_long.stderr, too_long
            assert ros2("param", "get", "/recorder_node", "image_period_s").stdout == "Double value is: 1.0\n"

            described = ros2("param", "describe", "/recorder_node", "image_stride", "image_period_s")
            assert described.returncode == 0, described
            lines = described.stdout.splitlines()
            assert lines[:2] == ["Parameter name: image_stride", "  Type: integer"]
            assert lines[3:8] == ["  Constraints:", "    Read only: true", "    Min value: 1", "    Max value: 16",
                                  "    Step: 1"], lines
            assert lines[8:10] == ["Parameter name: image_period_s", "  Type: double"], lines
            assert lines[10].startswith("  Description: Sim time between") and "[live: a set takes effect" in lines[10]
            assert lines[11:] == ["  Constraints:", "    Min value: 0.0", "    Max value: 60.0"], lines
    finally:
        assert proc.stop() == 0, proc.output()[-3000:]
    with open_reader([bag]) as reader:
        stamps = [t for _c, t, _raw in reader.messages([c for c in reader.connections if c.topic == "/joint_states"])]
    before = [t for t in stamps if t < 1_000_000_000]
    after = [t for t in stamps if t >= 1_000_000_000]
    assert len(before) == 1, stamps
    assert len(after) > BURST // 2, f"{len(after)} of {BURST} kept at period 0 (best effort may drop a few)"


graph = test_graph_policy.graph
"""The sim, primitives and camera nodes of tests/test_graph_policy.py, with a client that collects the statuses."""


@pytest.mark.slow
def test_policy_budget_and_impedance_gains_are_live(graph: dict) -> None:
    """Set while the episode's first goal runs: the policy's budget ends the episode after the second goal, the
    primitives' stiffness is in force from that second goal on; a read-only parameter of each node is refused (sim_node
    and camera_node have only read-only ones)."""
    from qdp_interfaces.msg import PrimitiveStatus as S

    node = spec("policy_node", "qdp_policy", ["policy.yaml"],
                [f"checkpoint:={graph['tmp'] / 'untrained.pt'}", "max_interactions:=4", "history_wait_s:=1.0",
                 "stop_on_value:=false"])
    policy = Proc(node, graph["tmp"], graph["env"])
    try:
        wait_for(graph["spin"], lambda: [s for s in graph["statuses"] if s.state == S.RUNNING], TIMEOUT_S,
                 "the policy's first goal to run")
        for name, param, value in (("policy_node", "max_interactions", "2"),
                                   ("primitives_node", "impedance.translational_stiffness_n_per_m", "1200.0")):
            done = ros2("param", "set", f"/{name}", param, value, timeout_s=LOADED_S)
            assert (done.returncode, done.stdout) == (0, "Set parameter successful\n"), done
        for name, param, value in (("policy_node", "checkpoint", "other.pt"),
                                   ("primitives_node", "node.control_period_s", "0.002"),
                                   ("sim_node", "seed", "3"), ("camera_node", "rate_hz", "2.0")):
            refused = ros2("param", "set", f"/{name}", param, value, timeout_s=LOADED_S)
            assert refused.stderr == f"Setting parameter failed: Trying to set a read-only parameter: {param}.\n"
        wait_for(graph["spin"], lambda: not policy.alive(), TIMEOUT_S, "the policy to end the episode")
    finally:
        assert policy.stop() == 0, policy.output()[-3000:]
    log = policy.output()
    assert "parameters in force: max_interactions 4 -> 2" in log and "done after 2 interactions" in log, log[-3000:]
    primitives = (graph["tmp"] / "primitives_node.log").read_text()
    accepted = [i for i, line in enumerate(primitives.splitlines()) if " ACCEPTED: " in line or " REJECTED: " in line]
    in_force = [i for i, line in enumerate(primitives.splitlines())
                if "parameters in force: impedance.translational_stiffness_n_per_m 1500.0 -> 1200.0" in line]
    assert len(accepted) == 2 and len(in_force) == 1 and accepted[0] < in_force[0] < accepted[1], primitives[-3000:]
