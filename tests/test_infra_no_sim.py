"""The nodes a real cell keeps (policy_node, primitives_node, coverage_node) come up with the simulator made
unimportable: in a fresh interpreter where `import pybullet` and `import qdp_franka_sim` fail, the nodes are built from
their shipped parameter files, declare their parameters and create their topics, the self-filter draws the arm, and a
goal is planned and given its first torque by the controller."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from graph_util import graph_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]  # about 20 s: torch, the checkpoint and the meshes load

REPO = Path(__file__).resolve().parents[1]
SENTINEL = "QDP_NO_SIM_RESULT="
BLOCKED = ("pybullet", "pybullet_data", "qdp_franka_sim")
"""Top-level modules the nodes of a real cell must run without."""

_NO_SIM_CODE = r"""
import importlib.abc, json, sys

BLOCKED = set(json.loads(sys.argv[1]))

class BlockSim(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if fullname.partition(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {fullname!r} (blocked: a real cell has no simulator)",
                                      name=fullname)
        return None

sys.meta_path.insert(0, BlockSim())
out = {}
try:
    import pybullet  # noqa: F401
    out["guard"] = "pybullet imported: the guard does not work"
except ModuleNotFoundError:
    out["guard"] = "blocked"

import dataclasses

import numpy as np
import rclpy

from qdp_common.core.camera import CameraConfig
from qdp_common.core.robot import HOME_Q
from qdp_common.paths import config_dir
from qdp_perception.core.self_filter import RobotSelfFilter
from qdp_perception.ros.coverage_node import CoverageNode
from qdp_policy.ros.policy_node import PolicyNode
from qdp_primitives.core.primitives import PrimitiveGoal
from qdp_primitives.core.stepper import PrimitiveRun, Torque
from qdp_primitives.ros.primitives_node import PrimitivesNode

cfg = config_dir()
files = [cfg / "primitives.yaml", cfg / "bringup.yaml", cfg / "policy.yaml", cfg / "coverage.yaml"]
rclpy.init(args=["no_sim", "--ros-args", *[a for f in files for a in ("--params-file", str(f))]])
nodes = {"primitives_node": PrimitivesNode(), "policy_node": PolicyNode(), "coverage_node": CoverageNode()}
for name, node in nodes.items():
    out[name] = {"parameters": sorted(node._parameters),
                 "publishers": sorted(p.topic_name for p in node.publishers),
                 "subscriptions": sorted(s.topic_name for s in node.subscriptions),
                 "clients": sorted(c.srv_name for c in node.clients),
                 "action_clients": sorted(name for name, _client in getattr(node, "hand", {}).values())}
prims = nodes["primitives_node"]
out["workspace"] = {name: dataclasses.asdict(ws) for name, ws in
                    (("primitives_node", prims.workspace), ("policy_node", nodes["policy_node"].runner.workspace))}
run = PrimitiveRun(PrimitiveGoal("pick_and_place", np.array([0.5, 0.0, 0.005]), np.array([0.6, 0.1, 0.005]),
                                 lift_height_m=0.1, duration_s=10.0), prims.config.primitives, prims.workspace,
                   prims.controller, np.array(HOME_Q))
first = run.start(np.array(HOME_Q), np.zeros(7))
out["first_torque_finite"] = isinstance(first, Torque) and bool(np.all(np.isfinite(first.torque_nm)))
with RobotSelfFilter() as f:
    out["arm_pixels"] = int(f.mask(np.array(HOME_Q), CameraConfig().policy_camera()).sum())
for node in nodes.values():
    node.destroy_node()
rclpy.shutdown()
out["loaded"] = sorted({m.partition(".")[0] for m in sys.modules} & BLOCKED)
print("QDP_NO_SIM_RESULT=" + json.dumps(out))
"""


@pytest.fixture(scope="module")
def no_sim() -> dict:
    proc = subprocess.run([sys.executable, "-c", _NO_SIM_CODE, json.dumps(BLOCKED)], capture_output=True, text=True,
                          timeout=300, cwd=REPO, env=graph_env())
    lines = [line for line in proc.stdout.splitlines() if line.startswith(SENTINEL)]
    assert proc.returncode == 0 and lines, (f"the nodes did not come up without the simulator (rc "
                                            f"{proc.returncode}):\n{proc.stderr[-6000:]}")
    return json.loads(lines[-1][len(SENTINEL):])


def test_the_simulator_is_unimportable_there_and_stays_unloaded(no_sim: dict) -> None:
    assert no_sim["guard"] == "blocked"
    assert no_sim["loaded"] == []


def test_primitives_node_declares_its_parameters_and_creates_its_interfaces(no_sim: dict) -> None:
    node = no_sim["primitives_node"]
    assert {"node.control_period_s", "workspace.x_min_m", "impedance.translational_stiffness_n_per_m",
            "primitives.lift_heights_m"} <= set(node["parameters"])
    assert {"/control/torque_command", "/primitive_status", "/diagnostics"} <= set(node["publishers"])
    assert {"/control/joint_state", "/primitive_goal", "/episode"} <= set(node["subscriptions"])
    assert node["action_clients"] == ["franka_gripper/grasp", "franka_gripper/move"]
    assert no_sim["first_torque_finite"]  # planning and the impedance law run without the simulator


def test_policy_node_declares_its_parameters_and_creates_its_interfaces(no_sim: dict) -> None:
    node = no_sim["policy_node"]
    assert {"checkpoint", "self_filter", "max_interactions"} <= set(node["parameters"])
    assert {"/primitive_goal", "/policy/q_pick", "/policy/q_place", "/policy/decision",
            "/policy/episode_end"} <= set(node["publishers"])
    assert {"/rgb/image_raw", "/depth_to_rgb/image_raw", "/rgb/camera_info", "/joint_states",
            "/primitive_status"} <= set(node["subscriptions"])
    assert no_sim["arm_pixels"] > 100  # the self-filter draws the arm at the ready posture


def test_coverage_node_declares_its_parameters_and_creates_its_interfaces(no_sim: dict) -> None:
    node = no_sim["coverage_node"]
    assert {"period_s", "cloth_flat_area_m2", "self_filter", "robot.joint_prefix"} <= set(node["parameters"])
    assert "/perception/coverage" in node["publishers"]
    assert {"/rgb/image_raw", "/depth_to_rgb/image_raw", "/rgb/camera_info", "/joint_states",
            "/episode"} <= set(node["subscriptions"])


def test_the_nodes_act_in_the_workspace_the_sim_runs(no_sim: dict) -> None:
    """One workspace: primitives_node's validation and policy_node's view (with their shipped files) use the
    sim's, as training and sim_node under the bring-up profile load it."""
    from qdp_common.workspace import Workspace
    from qdp_franka_sim.core.load import load_profiled_sim_config, load_sim_config

    sim = {load_sim_config().workspace, load_profiled_sim_config().workspace}
    nodes = {Workspace(**no_sim["workspace"][name]) for name in ("primitives_node", "policy_node")}
    assert sim == nodes == {Workspace()}
