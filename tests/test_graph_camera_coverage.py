"""Coverage from the camera in the statuses, as on a real cell and without a policy: coverage_node measures the
camera's coverage of the newest image pair every `period_s` of image time, also while a goal runs, and publishes it on
`perception/coverage`; primitives_node, with `node.coverage_topic:=perception/coverage`, takes a hand-sent goal's
coverage before and after from it instead of the sim's ground truth (`episode`), which the test reads beside it."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from qdp_primitives.ros.goal_client import GoalClient

from graph_util import Proc, graph_env, raise_if_dead, spec

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TIMEOUT_S = 600.0


def test_the_statuses_carry_the_cameras_coverage(tmp_path: Path) -> None:
    import numpy as np

    from qdp_common.ros import qos
    from qdp_interfaces.msg import ClothCoverage
    from qdp_primitives.core.primitives import PrimitiveGoal

    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    procs = [Proc(spec("sim_node", "qdp_franka_sim", ["sim.yaml", "bringup.yaml"],
                       ["physics.grid_per_edge:=8", "seed:=5"]), tmp_path, env),
             Proc(spec("primitives_node", "qdp_primitives", ["primitives.yaml", "bringup.yaml"],
                       ["node.coverage_topic:=perception/coverage"]), tmp_path, env),
             Proc(spec("camera_node", "qdp_perception", ["camera.yaml"], ["image_scale:=0.25", "rate_hz:=5.0"]),
                  tmp_path, env),
             Proc(spec("coverage_node", "qdp_perception", ["coverage.yaml"], ["period_s:=0.5"]), tmp_path, env)]
    try:
        with GoalClient("camera_coverage_test_client", lambda: raise_if_dead(*procs)) as client:
            measured: list = []
            client.node.create_subscription(ClothCoverage, "perception/coverage", measured.append, qos.EVENTS)
            client.wait(lambda: measured and client.episodes, "the first measurement and the episode", TIMEOUT_S)
            pick = np.array([0.50, 0.0, 0.0])  # the seed-5 cloth lies around the workspace's centre (0.5, 0)
            client.send(PrimitiveGoal("dynamic", pick, pick + np.array([0.15, 0.0, 0.0]), mid_speed_mps=0.5), "by-hand")
            client.result("by-hand", TIMEOUT_S)
            seen = len(client.episodes)
            client.wait(lambda: len(client.episodes) > seen, "an episode state after the goal", 30.0)
    finally:
        for proc in procs:
            proc.stop()
    final = [s for s in client.statuses if s.state in (3, 4)]
    assert len(final) == 1, [(s.goal_id, s.state, s.reason) for s in client.statuses]
    status = final[0]
    values = {m.coverage for m in measured}
    assert len(measured) >= 3  # while the goal ran too, not only before and after it
    assert status.coverage_before in values and status.coverage_after in values, (status, sorted(values))
    assert all(math.isclose(m.covered_area_m2, m.coverage * m.flat_area_m2) for m in measured)
    # the camera's measurement of the state after the goal is the sim's ground truth within a few points
    after = next(m for m in measured if m.coverage == status.coverage_after)
    stamp = after.header.stamp.sec + after.header.stamp.nanosec * 1e-9
    truth = [e.coverage for e in client.episodes if e.header.stamp.sec + e.header.stamp.nanosec * 1e-9 >= stamp]
    assert truth and abs(truth[0] - status.coverage_after) < 0.05, (truth[:1], status.coverage_after)
    log = (tmp_path / "primitives_node.log").read_text()
    assert f"coverage {status.coverage_before:.3f} -> {status.coverage_after:.3f}" in log
