"""arm_container: sim_node and primitives_node in one process with their lockstep in memory. A goal runs to
SUCCEEDED (franka_gripper's actions and the statuses still cross DDS), no process can reach the control loop over DDS,
and per-node parameter overrides go to their node only."""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from graph_util import arm_container, graph_env, wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow]

GOAL_TIMEOUT_S = 300.0


@pytest.fixture(scope="module")
def container(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    import os

    from qdp_common.ros import qos
    from qdp_common.ros.client import private_node
    from qdp_interfaces.msg import EpisodeState, PrimitiveGoal, PrimitiveStatus

    tmp = tmp_path_factory.mktemp("container")
    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    proc = arm_container(tmp, env, ("physics.grid_per_edge:=8", "seed:=3"))
    client = private_node("container_test_client")
    node, executor = client.__enter__()
    statuses: list = []
    episode: list = []
    node.create_subscription(PrimitiveStatus, "primitive_status", statuses.append, qos.EVENTS)
    node.create_subscription(EpisodeState, "episode", episode.append, qos.LATCHED)
    pub = node.create_publisher(PrimitiveGoal, "primitive_goal", qos.CONTROL)

    def spin() -> None:
        executor.spin_once(timeout_sec=0.05)
        if not proc.alive():
            raise AssertionError(f"arm_container died:\n{proc.output()[-3000:]}")

    try:
        yield {"proc": proc, "node": node, "spin": spin, "statuses": statuses, "episode": episode, "pub": pub}
    finally:
        client.__exit__(None, None, None)
        proc.stop()


def test_a_goal_runs_to_success_through_the_in_memory_lockstep(container: dict) -> None:
    from qdp_primitives.core.primitives import PrimitiveGoal
    from qdp_primitives.ros.convert import goal_msg

    spin, statuses = container["spin"], container["statuses"]
    wait_for(spin, lambda: container["episode"] and container["pub"].get_subscription_count() > 0,
             what="the episode and primitives_node's goal subscription")
    pick = np.array([0.50, 0.0, 0.0])  # the seed-3 cloth lies around the workspace's centre (0.5, 0)
    goal = PrimitiveGoal("dynamic", pick, pick + np.array([0.15, 0.0, 0.0]), mid_speed_mps=0.5)
    container["pub"].publish(goal_msg(goal, "in-memory", 0))
    done = wait_for(spin,
                    lambda: next((s for s in statuses if s.goal_id == "in-memory" and s.state in (1, 3, 4)), None),
                    GOAL_TIMEOUT_S, "the goal to end")
    assert done.state == 3, done.reason  # SUCCEEDED
    assert done.progress == pytest.approx(1.0) and done.tracking_max_m < 0.02
    assert 0 < done.coverage_before <= 1.05 and 0 < done.coverage_after <= 1.05
    # primitives_node's own account: every planned step ran at 1 kHz of sim time, none had to resync.
    log = wait_for(spin, lambda: re.search(r"goal in-memory SUCCEEDED: .*?(\d+) control steps over ([\d.]+) s of sim "
                                           r"time in [\d.]+ s of wall time, (\d+) resyncs", container["proc"].output()),
                   30.0, "primitives_node's summary line")
    steps, sim_s, resyncs = int(log[1]), float(log[2]), int(log[3])
    assert steps > 1000 and steps == pytest.approx(1000 * sim_s, abs=2) and resyncs == 0
    assert "the 1 kHz lockstep runs in memory" in container["proc"].output()


def test_no_process_can_reach_the_control_loop_over_dds(container: dict) -> None:
    node = container["node"]
    wait_for(container["spin"], lambda: node.count_publishers("/joint_states") > 0, what="sim_node's joint_states")
    assert node.count_publishers("/control/joint_state") == 0
    assert node.count_subscribers("/control/torque_command") == 0
    assert node.count_subscribers("/control/joint_state") == 0


@pytest.mark.parametrize(("option", "message"), [
    ("--primitives-param=seed:=1", r"node 'primitives_node': unknown parameter\(s\) \['seed'\]"),
    ("--sim-param=seed", r"parameter override 'seed' must look like KEY:=VALUE"),
])
def test_a_bad_per_node_override_is_a_clear_error(tmp_path: Path, option: str, message: str) -> None:
    from qdp_common.paths import config_dir

    cfg = config_dir()
    exe = Path(sys.prefix) / "lib" / "qdp_bringup" / "arm_container"
    out = subprocess.run([str(exe), option, "--sim-param=node.start_episode:=false", "--ros-args",
                          "--params-file", str(cfg / "sim.yaml"),
                          "--params-file", str(cfg / "primitives.yaml"), "--params-file", str(cfg / "bringup.yaml")],
                         capture_output=True, text=True, timeout=120, env=graph_env())
    assert out.returncode != 0
    assert re.search(message, out.stdout + out.stderr), out.stdout + out.stderr
