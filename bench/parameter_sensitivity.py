"""Does the primitive parameter change the outcome? The paper's premise, measured in this sim.

On seeded crumpled cloths (the `normal` preset), one fixed pick-and-place rule (the
scripted corner rule: take the corner farthest from where it lies on a flat cloth at the workspace centre,
put it there) is executed with the fast gripper, sweeping each parameter over its set while the others
stay at the paper's MVP values (t = 10 s, h = 0.2 m). Every run starts from the same cloth, crumpled in
place anew (`tasks.crumple_fresh`, seeded per cloth, so bit for bit the same start for every value, which the
bench checks, with the cloth's flat rest shape; a start restored from a task set keeps its folds as rest shape and
unfolds less). Prints the mean coverage improvement per value; last line
`RESULT key=value ...`.

`--media vacuum carriers air` runs every sweep in each medium: PyBullet's vacuum, the drag's carrier bodies
anchored to the nodes with the drag coefficients at zero (the baseline for the drag: the carriers alone perturb
the run), and the air drag of qdp_franka_sim.core.aero. The cloth is crumpled in each medium's own world, so the
starts are the same for every value within a medium but not across media (the carriers and the air take part in
the crumpling); each medium's mean start coverage is printed. `--physics training` uses the
training physics of config/train.yaml (12 x 12 cloth, dt 2.5 ms, grasp radius 4.5 cm) instead of sim.yaml's.

    .venv/bin/python bench/parameter_sensitivity.py [--quick] [--cloths N] [--media vacuum carriers air]
        [--physics default|training] [--sweeps dynamic.mid_speed_mps ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from qdp_franka_sim.core.config import AeroConfig, SimConfig
from qdp_franka_sim.core.load import load_sim_config
from qdp_franka_sim.core.scripted import scripted_corner_action
from qdp_franka_sim.core.tasks import CrumpleFailed, crumple_fresh
from qdp_franka_sim.core.world import ClothExplodedError, ClothWorld
from qdp_policy.core.parameter_runs import make_goal, same_start
from qdp_policy.core.stats import standard_error
from qdp_primitives.core.executor import FastExecutor
from qdp_primitives.core.load import load_primitives_config
from qdp_primitives.core.primitives import GoalError, PrimitiveConfig

TARGET_PP = 10.0
MEDIA = {"vacuum": AeroConfig(enabled=False),
         "carriers": AeroConfig(enabled=True, normal_drag_coefficient=0.0, tangential_drag_coefficient=0.0),
         "air": AeroConfig(enabled=True)}
"""What the cloth moves through: PyBullet's vacuum, the drag's carrier bodies without drag, air."""


def sweeps(config: PrimitiveConfig, quick: bool) -> list[tuple[str, str, list[float]]]:
    """(primitive, swept parameter, values); quick keeps the extremes and the middle."""
    def pick(values: tuple[float, ...]) -> list[float]:
        return [values[0], values[len(values) // 2], values[-1]] if quick else list(values)

    return [
        ("pick_and_place", "lift_height_m", pick(config.lift_heights_m)),
        ("pick_and_place", "duration_s", pick(config.durations_s)),
        ("drag", "duration_s", pick(config.durations_s)),
        ("dynamic", "mid_speed_mps", pick(config.mid_speeds_mps)),
    ]


def print_sweep(primitive: str, name: str, per_value: dict[float, dict[int, float]]) -> float:
    """Print one sweep's table (`per_value`: value -> cloth -> improvement [pp]); return best minus worst mean
    improvement [pp]. Also the best value against the worst one paired on the cloths both ran, with its
    standard error: the cloths differ by far more than the values do."""
    means = {v: float(np.mean(list(d.values()))) for v, d in per_value.items() if d}
    spread = float(max(means.values()) - min(means.values())) if means else float("nan")
    print(f"\n{primitive}, sweeping {name} (others at the MVP values t = 10 s, h = 0.2 m, v = 0.1 m/s)")
    print("| value | mean improvement [pp] | std [pp] | runs |")
    print("|-------|-----------------------|----------|------|")
    for v, d in per_value.items():
        vals = list(d.values())
        print(f"| {v:g} | {np.mean(vals):+.1f} | {np.std(vals):.1f} | {len(vals)} |" if vals
              else f"| {v:g} | - | - | 0 |")
    print(f"best - worst: {spread:.1f} pp", end="")
    if len(means) >= 2:
        best, worst = max(means, key=means.get), min(means, key=means.get)
        both = sorted(set(per_value[best]) & set(per_value[worst]))
        diff = np.array([per_value[best][c] - per_value[worst][c] for c in both])
        print(f"; paired, {best:g} - {worst:g}: {diff.mean():+.1f} ± {standard_error(diff):.1f} pp (SE), better on "
              f"{int((diff > 0).sum())} of {diff.size} cloths", end="")
    print("", flush=True)
    return spread


def physics_config(which: str, mass_scale: float = 1.0, dt_s: float | None = None) -> SimConfig:
    """sim.yaml's config (the fast gripper) or the training physics of config/train.yaml, the cloth's mass and
    spring constants scaled by `mass_scale` (gravity scales with the mass, so the motion in vacuum is the same)."""
    sim = dataclasses.replace(load_sim_config(), with_arm=False)
    if which == "training":
        from qdp_policy.core.train_config import load_train_config  # the training physics is qdp_policy's config

        sim = dataclasses.replace(load_train_config().sim_config(), aero=sim.aero)
    c = sim.cloth
    def scaled(r: tuple[float, float]) -> tuple[float, float]:
        return (r[0] * mass_scale, r[1] * mass_scale)

    cloth = dataclasses.replace(c, mass_kg=scaled(c.mass_kg), stretch_stiffness=scaled(c.stretch_stiffness),
                                bend_stiffness=scaled(c.bend_stiffness), damping=scaled(c.damping))
    physics = sim.physics if dt_s is None else dataclasses.replace(sim.physics, time_step_s=dt_s)
    return dataclasses.replace(sim, cloth=cloth, physics=physics)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 cloths, 3 values per parameter")
    parser.add_argument("--cloths", type=int, default=None, help="number of crumpled cloths (default 20)")
    parser.add_argument("--sweeps", nargs="+", default=None, metavar="PRIMITIVE.PARAMETER",
                        help="only these sweeps, e.g. pick_and_place.lift_height_m dynamic.mid_speed_mps")
    parser.add_argument("--media", nargs="+", choices=tuple(MEDIA), default=["vacuum"],
                        help="vacuum, carriers (the drag's anchored bodies, no drag) and/or air, on the same starts")
    parser.add_argument("--physics", choices=("default", "training"), default="default",
                        help="sim.yaml's physics, or the training physics of config/train.yaml")
    parser.add_argument("--mass-scale", type=float, default=1.0,
                        help="scale the cloth's mass and every spring constant by this (the same motion in vacuum, "
                             "only the air sees the lighter cloth)")
    parser.add_argument("--dt", type=float, default=None, help="physics time step [s] (default: the physics')")
    parser.add_argument("--speeds", type=float, nargs="+", default=None, metavar="MPS",
                        help="dynamic mid-point speeds to sweep instead of primitives.yaml's (up to 2 m/s)")
    args = parser.parse_args()
    count = args.cloths or (3 if args.quick else 20)
    sim, prim = physics_config(args.physics, args.mass_scale, args.dt), load_primitives_config().primitives
    if args.speeds:
        prim = dataclasses.replace(prim, mid_speeds_mps=tuple(args.speeds))
    start = time.perf_counter()
    ranges = dataclasses.replace(sim.cloth, size_preset="normal", width_m=None, length_m=None)
    print(f"parameter_sensitivity: {count} cloths crumpled in place anew for every run; "
          f"mass {sim.cloth.mass_kg[0]:.3g}-{sim.cloth.mass_kg[1]:.3g} kg, grid {sim.physics.grid_per_edge}^2, "
          f"dt {sim.physics.time_step_s * 1e3:.2g} ms, fast gripper", flush=True)
    spreads: dict[str, float] = {}
    failures = 0
    chosen = [s for s in sweeps(prim, args.quick) if args.sweeps is None or f"{s[0]}.{s[1]}" in args.sweeps]
    for primitive, name, values in chosen:
        for medium in args.media:
            label = f"{primitive} [{medium}]" if len(args.media) > 1 else primitive
            per_value: dict[float, dict[int, float]] = {v: {} for v in values}
            starts: list[float] = []
            with ClothWorld(dataclasses.replace(sim, aero=MEDIA[medium])) as world:
                for i in range(count):
                    start_coverage, start_vertices = None, None
                    for value in values:
                        try:  # the same seed gives the same cloth in the same world, bit for bit
                            crumple_fresh(world, np.random.default_rng([4242, i]), ranges)
                        except CrumpleFailed as exc:
                            failures += 1
                            print(f"  cloth {i} {label}: skipped: {exc}")
                            break
                        start_vertices = same_start(world, start_vertices, f"cloth {i} {label}")
                        if start_coverage is None:
                            start_coverage = world.coverage()
                            starts.append(start_coverage)
                        pick, place = scripted_corner_action(world)
                        goal = make_goal(primitive, name, value, pick, place)
                        try:
                            result = FastExecutor(world, prim, sim.workspace).run(goal)
                        except (ClothExplodedError, GoalError) as exc:
                            failures += 1
                            print(f"  cloth {i} {label} {name}={value}: skipped: {exc}")
                            continue
                        per_value[value][i] = 100.0 * (result.coverage_after - result.coverage_before)
                    print(f"  {label} {name}: cloth {i + 1}/{count} done ({time.perf_counter() - start:.0f} s)",
                          flush=True)
            print(f"{label}: mean start coverage {np.mean(starts):.3f} over {len(starts)} cloths", flush=True)
            key = f"{primitive}.{name}" + (f"_{medium}" if len(args.media) > 1 else "")
            spreads[key] = print_sweep(label, name, per_value)  # as soon as it is done

    print(f"\nwall time {time.perf_counter() - start:.0f} s; runs or cloths skipped (explosion, rejected goal, "
          f"failed crumple) {failures}")
    print("RESULT " + " ".join(f"spread_pp_{k.replace('.', '_')}={v:.1f}" for k, v in spreads.items())
          + f" target_pp={TARGET_PP} cloths={count}")


if __name__ == "__main__":
    main()
