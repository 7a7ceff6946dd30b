"""Simulator speed: physics step cost and real-time factor per cloth grid and world, render and coverage cost,
and cloth stability over seeded crumples. Prints tables; the last line is `RESULT key=value ...`.

    .venv/bin/python bench/sim_speed.py [--quick]

Baselines in the same run: PyBullet's classic soft-body world against the deformable world used by the
project (same mesh, same motion), and the arm-free fast gripper against the arm under torque control.
The SoftGym anchor (FleX on a CUDA GPU, about 55 fps on an RTX 3080) is quoted, not measured here.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pybullet as pb

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # tests/arm_util.py, shared with the tests
from qdp_common.core.coverage import coverage_from_mask, coverage_from_vertices
from qdp_franka_sim.core.config import ClothParams, ClothRanges, PhysicsConfig, SimConfig
from qdp_franka_sim.core.crumple import crumple
from qdp_franka_sim.core.gripper import ArmGripper, FastGripper
from qdp_franka_sim.core.mesh import ClothGrid
from qdp_franka_sim.core.world import ClothExplodedError, ClothWorld

from arm_util import arm_world
from report import table  # bench/report.py (the script directory is on sys.path)

CLOTH = ClothParams(width_m=0.5, length_m=0.5, mass_kg=0.2, stretch_stiffness=100.0, bend_stiffness=0.15,
                    damping=0.03, friction=0.8)
CLOTH_RANGES = ClothRanges(mass_kg=(CLOTH.mass_kg, CLOTH.mass_kg),
                           stretch_stiffness=(CLOTH.stretch_stiffness, CLOTH.stretch_stiffness))
"""The bench cloth (mid-range stiffness and mass of the defaults) as the config's ranges."""
SOFTGYM_FPS_RTX3080 = 55.0
HOLD_KP = np.array([100.0, 100.0, 100.0, 100.0, 30.0, 30.0, 10.0])
"""Joint stiffness of the hold [N m/rad]; the wrist's small inertias need low gains at 1 kHz."""
HOLD_KD = np.array([10.0, 10.0, 10.0, 10.0, 2.0, 2.0, 1.0])
"""Joint damping of the hold [N m s/rad]."""



def corner_lift_drag(world: ClothWorld, gripper: FastGripper, duration_s: float) -> float:
    """Grasp a corner, lift it 0.3 m and drag it 0.2 m sideways over `duration_s`; return wall s per step."""
    start = world.vertices()[0].copy()
    gripper.move(start)
    gripper.attach(0)
    dt = world.config.physics.time_step_s
    n = round(duration_s / dt)
    path = lambda i: start + np.array([0.2, 0.0, 0.3]) * np.sin(0.5 * np.pi * (i + 1) / n)
    t0 = time.perf_counter()
    world.step(n, lambda i: gripper.move(path(i), (path(i) - path(i - 1)) / dt))
    return (time.perf_counter() - t0) / n


def bench_deformable(grids: list[int], time_steps_s: list[float], duration_s: float) -> list[list[str]]:
    rows = []
    for n in grids:
        for dt in time_steps_s:
            physics = PhysicsConfig(grid_per_edge=n, time_step_s=dt, stability_limit=4.0)
            stability = physics.stability_number(CLOTH.stretch_stiffness, CLOTH.mass_kg)
            if stability > PhysicsConfig().stability_limit:
                rows.append(["deformable", f"{n}x{n}", f"{dt * 1e3:.1f}", f"{stability:.2f}", "unstable", "-", "-"])
                continue
            cfg = SimConfig(cloth=CLOTH_RANGES, physics=physics)
            with ClothWorld(cfg) as world:
                world.reset(CLOTH)
                step_s = corner_lift_drag(world, FastGripper(world, np.zeros(3)), duration_s)
            rows.append(["deformable", f"{n}x{n}", f"{dt * 1e3:.1f}", f"{stability:.2f}", f"{step_s * 1e3:.2f}",
                         f"{dt / step_s:.2f}", f"{1.0 / (step_s * round(1 / 60 / dt)):.0f}"])
    return rows


def bench_classic(grids: list[int], duration_s: float) -> tuple[list[list[str]], list[list[str]]]:
    """The classic soft-body world with the same mesh and motion; also check what it does with the inputs."""
    rows, checks = [], []
    dt = 1.0 / 240.0
    for n in grids:
        client = pb.connect(pb.DIRECT)
        with tempfile.TemporaryDirectory() as tmp:
            obj = ClothGrid(n, CLOTH.width_m, CLOTH.length_m).write_obj(Path(tmp) / "cloth.obj")
            pb.resetSimulation(physicsClientId=client)
            pb.setGravity(0, 0, -9.81, physicsClientId=client)
            pb.setTimeStep(dt, physicsClientId=client)
            box = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.65, 0.65, 0.025], physicsClientId=client)
            pb.createMultiBody(0, box, -1, [0.5, 0, -0.025], useMaximalCoordinates=True, physicsClientId=client)
            hang = {}
            for stiffness in (5.0, 300.0):
                cloth = pb.loadSoftBody(str(obj), basePosition=[0.51, 0, 0.004], mass=CLOTH.mass_kg, useMassSpring=1,
                                        useBendingSprings=1, springElasticStiffness=stiffness,
                                        springDampingStiffness=CLOTH.damping,
                                        springBendingStiffness=CLOTH.bend_stiffness, frictionCoeff=CLOTH.friction,
                                        collisionMargin=0.004, physicsClientId=client)
                verts = lambda c=cloth: np.array(pb.getMeshData(c, -1, flags=pb.MESH_DATA_SIMULATION_MESH,
                                                                physicsClientId=client)[1])  # noqa: B023 - called within this iteration
                start = verts()[0].copy()
                grip = pb.createMultiBody(1.0, -1, -1, start.tolist(), useMaximalCoordinates=True,
                                          physicsClientId=client)
                anchor = pb.createSoftBodyAnchor(cloth, 0, grip, -1, physicsClientId=client)
                steps = round(duration_s / dt)
                t0 = time.perf_counter()
                for i in range(steps):
                    pos = start + np.array([0.2, 0.0, 0.3]) * np.sin(0.5 * np.pi * (i + 1) / steps)
                    pb.resetBasePositionAndOrientation(grip, pos.tolist(), [0, 0, 0, 1], physicsClientId=client)
                    pb.stepSimulation(physicsClientId=client)
                step_s = (time.perf_counter() - t0) / steps
                # Hang from a fixed point high up, then release: does stiffness matter,
                # does the cloth stay on the table?
                top = start + np.array([0.0, 0.0, 0.85])
                for _ in range(round(1.5 / dt)):
                    pb.resetBasePositionAndOrientation(grip, top.tolist(), [0, 0, 0, 1], physicsClientId=client)
                    pb.resetBaseVelocity(grip, [0, 0, 0], [0, 0, 0], physicsClientId=client)
                    pb.stepSimulation(physicsClientId=client)
                hang[stiffness] = float(verts()[:, 2].max() - verts()[:, 2].min())
                pb.removeConstraint(anchor, physicsClientId=client)
                for _ in range(round(1.5 / dt)):
                    pb.stepSimulation(physicsClientId=client)
                below = float(verts()[:, 2].min())
                pb.removeBody(cloth, physicsClientId=client)
                pb.removeBody(grip, physicsClientId=client)
            pb.disconnect(client)
        rows.append(["classic", f"{n}x{n}", f"{dt * 1e3:.1f}", "n/a", f"{step_s * 1e3:.2f}", f"{dt / step_s:.2f}",
                     f"{1.0 / (step_s * 4):.0f}"])
        checks.append([f"{n}x{n}", f"{hang[5.0]:.3f}", f"{hang[300.0]:.3f}",
                       "no" if abs(hang[5.0] - hang[300.0]) < 1e-3 else "yes", f"{below:.3f}",
                       "yes" if below < -0.01 else "no"])
    return rows, checks


def gravity_torques(model, data, q: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    return pin.computeGeneralizedGravity(model, data, np.concatenate([q, [0.01, 0.01]]))[:7]


def bench_arm(grids: list[int], duration_s: float) -> list[list[str]]:
    """Arm under torque control at 1 kHz (gravity compensation + joint PD, Pinocchio) holding a cloth corner."""
    import example_robot_data

    robot = example_robot_data.load("panda")
    model, data = robot.model, robot.data
    rows = []
    for n in [4, *grids]:  # 4x4: a token cloth lying untouched, i.e. the arm alone
        with arm_world(n, CLOTH, SimConfig(cloth=CLOTH_RANGES)) as world:
            panda = world.panda
            assert panda is not None
            q0 = panda.joint_state().q_rad
            if n > 4:
                ArmGripper(world).attach(0)
            dt_s = world.config.physics.time_step_s
            steps = round(duration_s / dt_s)
            ctrl_s = 0.0

            def command(_i: int) -> None:
                nonlocal ctrl_s
                c0 = time.perf_counter()
                js = panda.joint_state()  # noqa: B023 - called within this iteration
                tau = gravity_torques(model, data, js.q_rad) + HOLD_KP * (q0 - js.q_rad) - HOLD_KD * js.dq_rad_s  # noqa: B023 - called within this iteration
                ctrl_s += time.perf_counter() - c0
                panda.apply_torques(np.clip(tau, -87.0, 87.0))  # noqa: B023 - called within this iteration

            t0 = time.perf_counter()
            world.step(steps, command)
            step_s = (time.perf_counter() - t0) / steps
            drift = float(np.abs(panda.joint_state().q_rad - q0).max())
        rows.append(["none (4x4 token)" if n == 4 else f"{n}x{n} held", f"{step_s * 1e3:.2f}",
                     f"{ctrl_s / steps * 1e3:.3f}", f"{dt_s / step_s:.2f}", f"{drift * 1e3:.2f}"])
    return rows


def bench_render_and_coverage(repeats: int) -> list[list[str]]:
    rows = []
    cfg = SimConfig()
    with ClothWorld(cfg) as world:
        world.reset(CLOTH)
        base = cfg.camera.calibration
        for w, h in ((128, 128), (400, 400), (640, 360), (1280, 720)):
            cam = dataclasses.replace(base, width_px=w, height_px=h, fx_px=base.fx_px * h / 720,
                                      fy_px=base.fy_px * h / 720, cx_px=w / 2, cy_px=h / 2).camera()
            t0 = time.perf_counter()
            for _ in range(repeats):
                view = world.render(cam)
            render_ms = (time.perf_counter() - t0) / repeats * 1e3
            t0 = time.perf_counter()
            for _ in range(repeats):
                cov = coverage_from_mask(view.cloth_mask, view.depth_m, cam, CLOTH.flat_area_m2)
            rows.append([f"render {w}x{h}", f"{render_ms:.1f}", f"mask coverage {cov:.4f} in "
                         f"{(time.perf_counter() - t0) / repeats * 1e3:.2f} ms"])
        verts, faces = world.vertices(), world.faces
        for res in (0.002, 0.001):
            t0 = time.perf_counter()
            for _ in range(repeats):
                cov = coverage_from_vertices(verts, faces, CLOTH.flat_area_m2, res)
            rows.append([f"vertex coverage @ {res * 1e3:.0f} mm", f"{(time.perf_counter() - t0) / repeats * 1e3:.1f}",
                         f"coverage {cov:.4f} (flat cloth: 1.0)"])
    return rows


def bench_stability(count: int) -> tuple[int, float, float, float]:
    """Crumple `count` seeded random cloths; return (explosions, mean coverage, min, wall s per crumple)."""
    cfg = SimConfig()
    exploded, coverages = 0, []
    t0 = time.perf_counter()
    with ClothWorld(cfg) as world:
        for seed in range(count):
            rng = np.random.default_rng(seed)
            try:
                world.reset(cfg.cloth.sample(rng))
                crumple(world, FastGripper(world, np.array([0.5, 0.0, 0.3])), rng)
                coverages.append(world.coverage())
            except ClothExplodedError as exc:
                exploded += 1
                print(f"  seed {seed}: {exc}")
    return exploded, float(np.mean(coverages)), float(np.min(coverages)), (time.perf_counter() - t0) / count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short runs (under a minute)")
    args = parser.parse_args()
    grids = [16, 20, 25]
    duration = 0.5 if args.quick else 2.0
    print(f"sim_speed: {'quick' if args.quick else 'full'} run, one core, PyBullet {pb.getAPIVersion()}")

    rows = bench_deformable(grids, [0.001, 0.0015, 0.002, 0.003], duration)
    classic_rows, checks = bench_classic(grids, duration)
    table("Cloth physics, fast gripper lifting and dragging a corner (0.5 x 0.5 m, 0.2 kg)",
          ["world", "grid", "dt [ms]", "k dt^2/m_node", "ms/step", "real-time factor", "fps (1/60 s frames)"],
          rows + classic_rows)
    print(f"(anchor, not measured here: SoftGym/FleX about {SOFTGYM_FPS_RTX3080:.0f} fps on an RTX 3080)")
    table("Classic world: does it honour the inputs? (hang by a corner, then release)",
          ["grid", "hang extent k=5 [m]", "hang extent k=300 [m]", "stiffness used", "lowest z after drop [m]",
           "fell through table"], checks)

    arm_rows = bench_arm(grids, 0.5 if args.quick else 2.0)
    table("Arm under torque control at 1 kHz (gravity comp. + joint PD via Pinocchio), cloth corner on the TCP",
          ["cloth", "ms/step", "controller ms", "real-time factor", "max joint drift [mrad]"], arm_rows)

    rc_rows = bench_render_and_coverage(3 if args.quick else 10)
    table("Rendering (ER_TINY_RENDERER) and coverage", ["what", "ms", "note"], rc_rows)

    count = 5 if args.quick else 100
    exploded, mean_cov, min_cov, per = bench_stability(count)
    table(f"Stability over {count} seeded crumples (default config: {SimConfig().physics.grid_per_edge}^2 grid)",
          ["crumples", "explosions", "mean coverage", "min coverage", "wall s per crumple"],
          [[str(count), str(exploded), f"{mean_cov:.3f}", f"{min_cov:.3f}", f"{per:.1f}"]])

    default_dt = f"{SimConfig().physics.time_step_s * 1e3:.1f}"
    rtf = {r[1]: float(r[5]) for r in rows if r[2] == default_dt and r[5] != "-"}
    best = {}
    for r in rows:
        if r[0] == "deformable" and r[5] != "-":
            best[r[1]] = max(best.get(r[1], 0.0), float(r[5]))
    arm_rtf = {r[0]: float(r[3]) for r in arm_rows}
    print(f"RESULT dt_ms={default_dt} rtf_deformable_16={rtf['16x16']} rtf_deformable_25_best_stable={best['25x25']} "
          f"rtf_classic_25={float(classic_rows[-1][5])} rtf_arm_1khz_16={arm_rtf['16x16 held']} "
          f"rtf_arm_1khz_25={arm_rtf['25x25 held']} explosions={exploded}/{count} target_fast_25_rtf=2.0 "
          f"target_arm_rtf=0.5")


if __name__ == "__main__":
    main()
