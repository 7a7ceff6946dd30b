"""Task sets: files of initial (crumpled) cloth states, so every evaluation starts from the same cloths.

A task file is a NumPy `.npz` archive holding
- `vertices`: (T, N*N, 3) float64 crumpled vertex positions [m],
- `meta`: a JSON string with the format version, the grid size, the set's name and seed, and per task the
  sampled `ClothParams`, the crumple steps and the coverage the state had when it was made.

Restoring a state sets the vertex positions with PyBullet's `resetMeshData`. Caveat (measured, see
README): PyBullet then takes the restored positions as the springs' rest lengths, so a restored cloth's
springs rest at their crumpled lengths: the bending springs remember the folds, and a restored cloth unfolds
markedly less than the cloth it was saved from (the policy's first move on evaluation cloth 1
gained +0.061 restored against +0.228 fresh). A task set is a fair comparison between methods, which all start
from the same file, but not a sample of the training distribution. Episodes that should start like training's
crumple the cloth in place with `crumple_fresh` (training, evaluation, sim_node), also in a world with the arm.

`python -m qdp_franka_sim.core.tasks --help` generates the train, normal-eval and large-eval sets.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qdp_common import cli
from qdp_franka_sim.core.config import ClothParams, ClothRanges, SimConfig
from qdp_franka_sim.core.crumple import CrumpleStep, crumple
from qdp_franka_sim.core.gripper import FastGripper
from qdp_franka_sim.core.load import load_sim_config
from qdp_franka_sim.core.world import ClothExplodedError, ClothWorld

FORMAT_VERSION = 1
MAX_REDRAWS = 20
"""A cloth that falls off the table or explodes while being crumpled is replaced by a new draw (seeded)."""
STANDARD_SETS: dict[str, tuple[str, int, int]] = {
    # name: (size preset, number of tasks, seed)
    "train": ("normal", 200, 1000),
    "normal_eval": ("normal", 20, 2000),
    "large_eval": ("large", 20, 3000),
}
"""The standard task sets: (cloth size preset, count, seed). Seeds differ so no eval cloth is a train cloth."""


class TaskFileError(ValueError):
    """A task file is missing, corrupt or does not fit the simulator config; the message says which."""


@dataclass(frozen=True)
class Task:
    """One initial state: the cloth, its crumpled vertices and how it was made."""

    cloth: ClothParams
    vertices_m: np.ndarray
    """(N*N, 3) float64 [m]."""
    crumple_steps: tuple[CrumpleStep, ...]
    coverage: float
    """Coverage of the state when generated."""


@dataclass(frozen=True)
class TaskSet:
    """A named, seeded list of tasks on an N x N grid."""

    name: str
    seed: int
    grid_per_edge: int
    tasks: tuple[Task, ...]

    def save(self, path: Path) -> Path:
        """Write the set to `path` (.npz); returns the path."""
        meta = {
            "format_version": FORMAT_VERSION,
            "name": self.name,
            "seed": self.seed,
            "grid_per_edge": self.grid_per_edge,
            "tasks": [
                {
                    "cloth": dataclasses.asdict(t.cloth),
                    "crumple_steps": [dataclasses.asdict(s) for s in t.crumple_steps],
                    "coverage": t.coverage,
                }
                for t in self.tasks
            ],
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        empty = np.zeros((0, self.grid_per_edge**2, 3))
        vertices = np.stack([t.vertices_m for t in self.tasks]) if self.tasks else empty
        with path.open("wb") as fh:
            np.savez_compressed(fh, vertices=vertices, meta=np.array(json.dumps(meta)))
        return path

    @staticmethod
    def load(path: Path, expect_grid_per_edge: int | None = None) -> TaskSet:
        """Read a task file; raises TaskFileError naming the file and the problem."""
        path = Path(path)
        if not path.is_file():
            raise TaskFileError(f"task file {path} does not exist; generate it with "
                                "`python -m qdp_franka_sim.core.tasks --out-dir DIR`")
        try:
            with np.load(path, allow_pickle=False) as data:
                vertices = np.asarray(data["vertices"], dtype=np.float64)
                meta = json.loads(str(data["meta"]))
        except (zipfile.BadZipFile, OSError, ValueError, KeyError, EOFError) as exc:
            raise TaskFileError(f"task file {path} is corrupt or not a qdp task file: {exc}") from exc
        return _from_parts(path, vertices, meta, expect_grid_per_edge)


def _from_parts(path: Path, vertices: np.ndarray, meta: dict, expect_n: int | None) -> TaskSet:
    try:
        version, n, entries = meta["format_version"], int(meta["grid_per_edge"]), meta["tasks"]
        if version != FORMAT_VERSION:
            raise TaskFileError(f"task file {path} has format version {version}; this code reads {FORMAT_VERSION}")
        if expect_n is not None and n != expect_n:
            raise TaskFileError(
                f"task file {path} holds {n}x{n} cloths but physics.grid_per_edge is {expect_n}: regenerate the "
                "task set or use the grid it was made with"
            )
        if vertices.shape != (len(entries), n * n, 3) or not np.all(np.isfinite(vertices)):
            raise TaskFileError(f"task file {path}: vertices of shape {vertices.shape} do not fit {len(entries)} "
                                f"tasks of {n}x{n} finite vertices")
        tasks = tuple(
            Task(
                cloth=ClothParams(**{**e["cloth"], "rgba": tuple(e["cloth"]["rgba"])}),
                vertices_m=vertices[i],
                crumple_steps=tuple(CrumpleStep(s["vertex_id"], s["lift_height_m"], tuple(s["drop_xy_m"]))
                                    for s in e["crumple_steps"]),
                coverage=float(e["coverage"]),
            )
            for i, e in enumerate(entries)
        )
        return TaskSet(str(meta["name"]), int(meta["seed"]), n, tasks)
    except TaskFileError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise TaskFileError(f"task file {path} has malformed metadata: {exc!r}") from exc


class CrumpleFailed(RuntimeError):
    """Every cloth drawn in a row fell off the table, exploded or ended out of reach while being crumpled."""


def crumple_fresh(world: ClothWorld, rng: np.random.Generator, ranges: ClothRanges | None = None,
                  max_redraws: int = MAX_REDRAWS, time_step_s: float | None = None,
                  on_redraw: Callable[[str], None] | None = None) -> tuple[ClothParams, list[CrumpleStep]]:
    """Draw a cloth from `ranges` (default: the world's) with `rng`, build it flat in `world` and crumple it
    there (`ClothWorld.reset(prepare=...)`: before the arm is added, at the physics step `time_step_s`,
    default the world's own), so the cloth keeps its flat rest shape. A cloth that explodes, falls off the
    table or ends out of reach is replaced by the next draw (`on_redraw(why)`), up to `max_redraws` times.
    Returns the cloth and the crumple steps. The same seed and physics step give the same cloth with or
    without the arm in the world."""
    ranges = ranges if ranges is not None else world.config.cloth
    steps: list[CrumpleStep] = []

    def prepare(w: ClothWorld) -> None:
        steps[:] = crumple(w, FastGripper(w, np.array([*w.config.workspace.centre_xy_m, 0.3])), rng)

    for _attempt in range(max_redraws + 1):
        cloth = ranges.sample(rng)
        try:
            world.reset(cloth, prepare=prepare, prepare_time_step_s=time_step_s)
            problem = out_of_reach(world)
        except ClothExplodedError as exc:  # fell off the table, or unstable: draw another cloth
            problem = str(exc)
        if problem is None:
            return cloth, steps
        if on_redraw is not None:
            on_redraw(problem)
    raise CrumpleFailed(f"{max_redraws + 1} cloths in a row failed to crumple within reach; check the cloth ranges")


def generate(config: SimConfig, name: str, size_preset: str, count: int, seed: int,
             progress: bool = False) -> TaskSet:
    """Sample `count` cloths of `size_preset` and crumple each, seeded by `seed`."""
    ranges = dataclasses.replace(config.cloth, size_preset=size_preset, width_m=None, length_m=None)
    cfg = dataclasses.replace(config, cloth=ranges)
    rng = np.random.default_rng(seed)
    tasks = []
    start = time.perf_counter()
    with ClothWorld(cfg) as world:
        for i in range(count):
            def redraw(problem: str, i: int = i) -> None:
                if progress:
                    print(f"[tasks] {name}: redrawing cloth {i}: {problem}", flush=True)

            cloth, steps = crumple_fresh(world, rng, ranges, MAX_REDRAWS, on_redraw=redraw)
            tasks.append(Task(cloth, world.vertices(), tuple(steps), world.coverage()))
            if progress:
                rate = (time.perf_counter() - start) / (i + 1)
                print(f"[tasks] {name}: {i + 1}/{count} coverage {tasks[-1].coverage:.2f} "
                      f"(ETA {rate * (count - i - 1):.0f} s)", flush=True)
    return TaskSet(name, seed, cfg.physics.grid_per_edge, tuple(tasks))


def out_of_reach(world: ClothWorld, slack_m: float = 0.05) -> str | None:
    """None if the cloth's centre lies within the workspace (xy, with `slack_m`), else what is wrong."""
    centre = world.vertices()[:, :2].mean(axis=0)
    ws = world.config.workspace
    if ws.x_min_m - slack_m <= centre[0] <= ws.x_max_m + slack_m and abs(centre[1]) <= ws.y_abs_max_m + slack_m:
        return None
    return f"crumpled cloth centred at ({centre[0]:.2f}, {centre[1]:.2f}) m, out of the robot's reach"


def restore(world: ClothWorld, task: Task) -> None:
    """Reset `world` to the task's initial state."""
    world.reset(task.cloth, task.vertices_m)


def sim_config_file(text: str) -> Path:
    """argparse type of a `--config` sim YAML: a file that loads as config/sim.yaml does (strictly)."""
    return cli.loadable_file(load_sim_config, "a sim_node YAML (config/sim.yaml's form)")(text)


@cli.entry_point("qdp_make_tasks")
def main(argv: list[str] | None = None) -> int:
    """Command line: generate the standard task sets (or a chosen subset) as .npz files."""
    parser = cli.ArgumentParser(prog="qdp_make_tasks", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out-dir", type=cli.output_dir, default=Path("outputs/tasks"), help="directory for <set>.npz")
    parser.add_argument("--sets", nargs="+", default=list(STANDARD_SETS), choices=list(STANDARD_SETS))
    parser.add_argument("--count", type=cli.positive_int, default=None, help="override the number of tasks per set")
    parser.add_argument("--config", type=sim_config_file, default=None, help="sim YAML (default: config/sim.yaml)")
    args = parser.parse_args(argv)
    config = load_sim_config(args.config)
    if cli.check_only():
        return cli.checked("qdp_make_tasks")
    for name in args.sets:
        preset, count, seed = STANDARD_SETS[name]
        task_set = generate(config, name, preset, args.count or count, seed, progress=True)
        path = args.out_dir / f"{name}.npz"
        with cli.staged(path) as partial:  # a set is complete or absent, never cut short
            task_set.save(partial)
        cov = [t.coverage for t in task_set.tasks]
        print(f"[tasks] wrote {path}: {len(cov)} tasks, coverage mean {np.mean(cov):.2f} "
              f"min {np.min(cov):.2f} max {np.max(cov):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
