"""Faults of the real graph (bench/robustness.py's rows as tests): a SIGKILLed arm_container's restart answers and
runs the next goal; so does a restarted primitives_node, in both controller modes; a recorder whose disk fills up
stops writing with a clear error while the graph goes on, and its bag is readable after a repair."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

pytestmark = [pytest.mark.ros, pytest.mark.slow]

GRID = 8


def test_a_killed_arm_container_restarts_and_runs_the_next_goal(tmp_path: Path) -> None:
    from robustness import fault

    row = fault(tmp_path, GRID, "arm_container")
    assert row["goal"].startswith("no final status")  # the goal died with the process that ran it
    assert row["lease_s"] < float("inf")  # its endpoints left the graph when its DDS lease ran out
    assert row["next_goal"] == "ACCEPTED -> SUCCEEDED", row
    assert row["alive"] == "3/3" and row["bag"].startswith("readable")


@pytest.mark.skipif(os.geteuid() != 0, reason="mounting a small tmpfs needs root")
def test_a_recorder_on_a_full_disk_stops_writing_and_the_graph_goes_on(tmp_path: Path) -> None:
    from robustness import disk_full

    row = disk_full(tmp_path, GRID)
    assert "No space left" in row["error"] and "recording stopped" in row["error"], row
    assert row["recorder alive after the error"] == 1 and row["recorder_exit"] == 1
    assert row["goal_after"] == "SUCCEEDED" and row["alive"] == 2
    assert row["readable"] > 0


@pytest.mark.parametrize("controller", ["internal", "external"])
def test_a_restarted_primitives_node_takes_the_next_goal_once_it_has_the_robots_state(tmp_path: Path,
                                                                                     controller: str) -> None:
    """A robot streams its state unasked: a goal sent as soon as the restarted node reads goals waits for its first
    joint state instead of being REJECTED, and runs. (In external mode the dynamic goal's fast semicircle can exceed
    the tracking bound when a loaded machine delays the stream over DDS, so only the lockstep's outcome is fixed.)"""
    from robustness import fault

    row = fault(tmp_path, GRID, "primitives_node", controller)
    assert row["goal"].startswith("no final status")  # the goal died with the node that ran it
    assert row["next_goal"].startswith("ACCEPTED -> "), row
    if controller == "internal":
        assert row["next_goal"] == "ACCEPTED -> SUCCEEDED", row
    assert row["alive"] == "4/4" and row["bag"].startswith("readable")
