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

from qdp_primitives.ros.goal_client import GoalClient

from graph_util import Proc, arm_container, graph_env, raise_if_dead

pytestmark = [pytest.mark.ros, pytest.mark.slow]

GOAL_TIMEOUT_S = 300.0


@pytest.fixture(scope="module")
def container(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Proc, GoalClient]]:
    import os

    tmp = tmp_path_factory.mktemp("container")
    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    proc = arm_container(tmp, env, ("physics.grid_per_edge:=8", "seed:=3"))
    try:
        with GoalClient("container_test_client", lambda: raise_if_dead(proc)) as client:
            yield proc, client
    finally:
        proc.stop()


def test_a_goal_runs_to_success_through_the_in_memory_lockstep(container: tuple[Proc, GoalClient]) -> None:
    from qdp_primitives.core.primitives import PrimitiveGoal

    proc, client = container
    client.wait(lambda: client.episodes, "the episode")
    pick = np.array([0.50, 0.0, 0.0])  # the seed-3 cloth lies around the workspace's centre (0.5, 0)
    goal = PrimitiveGoal("dynamic", pick, pick + np.array([0.15, 0.0, 0.0]), mid_speed_mps=0.5)
    client.send(goal, "in-memory")
    done = client.result("in-memory", GOAL_TIMEOUT_S)
    assert done.state == 3, done.reason  # SUCCEEDED
    assert done.progress == pytest.approx(1.0) and done.tracking_max_m < 0.02
    assert 0 < done.coverage_before <= 1.05 and 0 < done.coverage_after <= 1.05
    # primitives_node's own account: every planned step ran at 1 kHz of sim time, none had to resync.
    log = client.wait(lambda: re.search(r"goal in-memory SUCCEEDED: .*?(\d+) control steps over ([\d.]+) s of sim "
                                        r"time in [\d.]+ s of wall time, (\d+) resyncs", proc.output()),
                      "primitives_node's summary line", 30.0)
    steps, sim_s, resyncs = int(log[1]), float(log[2]), int(log[3])
    assert steps > 1000 and steps == pytest.approx(1000 * sim_s, abs=2) and resyncs == 0
    assert "the 1 kHz lockstep runs in memory" in proc.output()


def test_no_process_can_reach_the_control_loop_over_dds(container: tuple[Proc, GoalClient]) -> None:
    node = container[1].node
    container[1].wait(lambda: node.count_publishers("/joint_states") > 0, "sim_node's joint_states")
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
