"""One workspace: the simulator's (cloth placement, camera centre, task checks) and the goal validation's
(primitives_node, policy_node) come from one source, the defaults of qdp_common.workspace.Workspace; no shipped
parameter file sets it for one node only. (tests/test_infra_no_sim.py checks the nodes as built from their files.)"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from qdp_common.paths import config_dir
from qdp_common.workspace import Workspace
from qdp_franka_sim.core.load import load_profiled_sim_config, load_sim_config

CONFIG_FILES = sorted(config_dir().glob("*.yaml"))


def _workspace_keys(tree: object, path: str = "") -> list[str]:
    """The dotted paths of every `workspace` key in a YAML tree."""
    if not isinstance(tree, dict):
        return []
    found = []
    for key, value in tree.items():
        here = f"{path}.{key}" if path else str(key)
        found += [here] if key == "workspace" else _workspace_keys(value, here)
    return found


def test_the_walk_finds_a_workspace_key_at_any_depth() -> None:
    assert _workspace_keys({"sim_node": {"ros__parameters": {"workspace": {"x_min_m": 0.2}}}}) == [
        "sim_node.ros__parameters.workspace"]
    assert _workspace_keys({"sim_node": {"ros__parameters": {"seed": 0}}}) == []


@pytest.mark.parametrize("path", CONFIG_FILES, ids=lambda p: p.name)
def test_no_parameter_file_sets_the_workspace(path: Path) -> None:
    keys = _workspace_keys(yaml.safe_load(path.read_text()))
    assert not keys, (f"{path.name} sets {keys}: the workspace is one source, qdp_common/workspace.py's defaults, "
                      "which the sim and every node load; change it there")


def test_the_sim_loads_the_workspace_the_validation_uses() -> None:
    assert len(CONFIG_FILES) >= 5  # the walk above did see the shipped files
    assert load_sim_config().workspace == load_profiled_sim_config().workspace == Workspace()
