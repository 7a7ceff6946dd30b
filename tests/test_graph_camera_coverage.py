"""Coverage from the camera in the statuses, as on a real cell: policy_node measures the camera's coverage while
goals run (`coverage_period_s`) and publishes it on `policy/coverage`; primitives_node, with
`node.coverage_topic:=policy/coverage`, takes each goal's coverage before and after from it instead of the sim's
ground truth (`episode`), which the test reads beside it."""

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
    from qdp_common.ros import qos
    from qdp_interfaces.msg import ClothCoverage
    from qdp_policy.core.inference import write_untrained_checkpoint

    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    checkpoint = write_untrained_checkpoint(tmp_path / "untrained.pt", "pick_and_place", seed=1)
    procs = [Proc(spec("sim_node", "qdp_franka_sim", ["sim.yaml", "bringup.yaml"],
                       ["physics.grid_per_edge:=8", "seed:=5"]), tmp_path, env),
             Proc(spec("primitives_node", "qdp_primitives", ["primitives.yaml", "bringup.yaml"],
                       ["node.coverage_topic:=policy/coverage"]), tmp_path, env),
             Proc(spec("camera_node", "qdp_perception", ["camera.yaml"], ["image_scale:=0.25", "rate_hz:=5.0"]),
                  tmp_path, env)]
    policy = Proc(spec("policy_node", "qdp_policy", ["policy.yaml"],
                       [f"checkpoint:={checkpoint}", "max_interactions:=1", "history_wait_s:=1.0",
                        "stop_on_value:=false", "coverage_period_s:=0.5"]), tmp_path, env)
    try:
        with GoalClient("camera_coverage_test_client", lambda: raise_if_dead(*procs)) as client:
            measured: list = []
            client.node.create_subscription(ClothCoverage, "policy/coverage", measured.append, qos.EVENTS)
            client.wait(lambda: not policy.alive(), "the policy's one-goal episode", TIMEOUT_S)
            client.wait(lambda: measured and client.episodes, "the last measurements", 10.0)
    finally:
        code = policy.stop()
        for proc in procs:
            proc.stop()
    assert code == 0, policy.output()[-3000:]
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
