"""Task files: round trip, restore, and clear errors for missing, corrupt and mismatched files."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from qdp_franka_sim.core.config import CrumpleConfig, PhysicsConfig, SimConfig
from qdp_franka_sim.core.tasks import TaskFileError, TaskSet, generate, out_of_reach, restore
from qdp_franka_sim.core.world import ClothWorld

FAST = SimConfig(physics=PhysicsConfig(grid_per_edge=8),
                 crumple=CrumpleConfig(repetitions=(1, 1), settle_s=0.5))


@pytest.fixture(scope="module")
def small_set() -> TaskSet:
    return generate(FAST, "unit", "towel", 2, seed=7)


def test_round_trip_keeps_every_field(small_set: TaskSet, tmp_path: Path) -> None:
    path = small_set.save(tmp_path / "unit.npz")
    loaded = TaskSet.load(path, expect_grid_per_edge=8)
    assert (loaded.name, loaded.seed, loaded.grid_per_edge) == ("unit", 7, 8)
    assert len(loaded.tasks) == 2
    for a, b in zip(small_set.tasks, loaded.tasks):
        assert a.cloth == b.cloth
        assert a.crumple_steps == b.crumple_steps
        assert a.coverage == pytest.approx(b.coverage)
        np.testing.assert_array_equal(a.vertices_m, b.vertices_m)


def test_generation_is_seeded(small_set: TaskSet) -> None:
    again = generate(FAST, "unit", "towel", 2, seed=7)
    np.testing.assert_allclose(again.tasks[1].vertices_m, small_set.tasks[1].vertices_m, atol=1e-9)
    towel = small_set.tasks[0].cloth
    assert (towel.width_m, towel.length_m) == pytest.approx((0.3, 0.5))
    assert all(t.coverage < 0.95 for t in small_set.tasks), "crumpling should leave the cloth crumpled"


def test_restore_puts_the_cloth_where_the_file_says(small_set: TaskSet) -> None:
    task = small_set.tasks[0]
    with ClothWorld(FAST) as world:
        restore(world, task)
        np.testing.assert_allclose(world.vertices(), task.vertices_m, atol=0.01)  # one settling step apart
        assert world.coverage() == pytest.approx(task.coverage, abs=0.02)
        world.run_for(0.5)
        assert world.coverage() == pytest.approx(task.coverage, abs=0.05), "a restored state must stay put"


def test_missing_file_says_how_to_make_one(tmp_path: Path) -> None:
    with pytest.raises(TaskFileError, match="does not exist.*qdp_franka_sim.core.tasks"):
        TaskSet.load(tmp_path / "nope.npz")


def test_corrupt_file_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip archive at all")
    with pytest.raises(TaskFileError, match="corrupt"):
        TaskSet.load(bad)


def test_truncated_file_is_a_clear_error(small_set: TaskSet, tmp_path: Path) -> None:
    path = small_set.save(tmp_path / "t.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(TaskFileError, match="corrupt"):
        TaskSet.load(path)


def test_grid_mismatch_names_both_grids(small_set: TaskSet, tmp_path: Path) -> None:
    path = small_set.save(tmp_path / "t.npz")
    with pytest.raises(TaskFileError, match="8x8 cloths but physics.grid_per_edge is 16"):
        TaskSet.load(path, expect_grid_per_edge=16)


def test_malformed_metadata_and_bad_vertices(small_set: TaskSet, tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    vertices = np.stack([t.vertices_m for t in small_set.tasks])
    np.savez(path, vertices=vertices, meta=np.array(json.dumps({"format_version": 1, "grid_per_edge": 8})))
    with pytest.raises(TaskFileError, match="malformed metadata"):
        TaskSet.load(path)
    good = small_set.save(tmp_path / "g.npz")
    with np.load(good) as data:
        meta = str(data["meta"])
    vertices[0, 0, 0] = np.nan
    np.savez(path, vertices=vertices, meta=np.array(meta))
    with pytest.raises(TaskFileError, match="finite vertices"):
        TaskSet.load(path)
    np.savez(path, vertices=vertices, meta=np.array(meta.replace('"format_version": 1', '"format_version": 99')))
    with pytest.raises(TaskFileError, match="format version 99"):
        TaskSet.load(path)


def test_restoring_into_another_grid_is_rejected(small_set: TaskSet) -> None:
    other = dataclasses.replace(FAST, physics=PhysicsConfig(grid_per_edge=10))
    with ClothWorld(other) as world:
        with pytest.raises(ValueError, match=r"shape \(64, 3\), expected \(100, 3\)"):
            restore(world, small_set.tasks[0])


@pytest.mark.slow
def test_generated_tasks_are_in_reach_even_for_the_largest_lightest_cloths() -> None:
    extreme = dataclasses.replace(SimConfig().cloth, mass_kg=(0.1, 0.1), stretch_stiffness=(40.0, 40.0),
                                  damping=(0.01, 0.01))
    config = dataclasses.replace(SimConfig(), cloth=extreme)
    task_set = generate(config, "extreme", "large", 3, seed=0)
    with ClothWorld(config) as world:
        for task in task_set.tasks:
            restore(world, task)
            assert out_of_reach(world) is None
