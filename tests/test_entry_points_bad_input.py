"""Every command a user types refuses bad input in one line (qdp_common.cli's contract): exit code 2 for what was
typed wrong, 1 for a failure at run time, one stderr line naming the argument, no traceback, the output directory
as it was. The table below is checked against the console scripts of every package's setup.py and scripts/*.sh:
a new entry point without bad-input rows fails `test_every_entry_point_has_a_table_entry`.

Default run: each entry point's `main(argv)` in process with QDP_CHECK_ONLY=1 (a row that wrongly passes stops
before real work and fails on its exit code), the shell scripts as subprocesses; a hypothesis fuzz of argument
lists for qdp_bringup, qdp_bag_report, qdp_evaluate, qdp_compare and qdp_train (a few examples; >= 1000 each in
the slow variant). Slow (CI): a
subprocess sample of the table through the installed console scripts."""

from __future__ import annotations

import importlib
import io
import os
import re
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass, field
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros  # the ros2 rows, and the bags the fixture records with rclpy's serialization

REPO = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.prefix) / "bin"

PENDING: dict[str, str] = {
}
"""Entry points found without table rows yet, each with the reason; phase 2 removes names from here."""
NOT_COMMANDS = {"env.sh": "sourced by run.sh and test.sh, never run by a user"}


def console_scripts() -> dict[str, str]:
    """{console script: 'module:function'} from every package's setup.py."""
    found = {}
    for setup in sorted(REPO.glob("src/*/setup.py")):
        for name, target in re.findall(r"[\"'](\w+)\s*=\s*([\w.]+:\w+)[\"']", setup.read_text()):
            found[name] = target
    return found


def shell_scripts() -> list[str]:
    return sorted(p.name for p in (REPO / "scripts").glob("*.sh"))


@dataclass(frozen=True)
class Case:
    argv: tuple[str, ...]
    code: int
    names: str
    """What the stderr line must contain: the argument (or the value) it is about."""
    env: dict[str, str] = field(default_factory=dict)


def C(argv: str | list[str], code: int, names: str, **env: str) -> Case:
    return Case(tuple(argv.split() if isinstance(argv, str) else argv), code, names, env)


# Placeholders, filled per test from the `files` fixture: {f} a regular file, {d} a directory, {m} a missing path,
# {ro} a read-only directory (a read-only tmpfs; rows using it skip where it cannot be mounted), {y} corrupt
# YAML, {ly} YAML holding a list, {pt} a corrupt checkpoint, {bs} a sim YAML with an unknown key, {bp} a profile
# with an unknown sim_node key, {kb} a killed bag with a corrupt .mcap, {cb} a complete bag with corrupt
# metadata, {gb} a good bag (one goal), {nb} a complete bag without goals, {eb} an empty directory, {u} a regular
# file that cannot be read (/proc/self/mem: EIO; root reads any file mode), {out} the output directory whose
# contents must not change; qdp_policy's (`_policy_files`): {ck} {ckd} {cs} {mk} checkpoints, {ev} {nq} {ec} {cc}
# evaluations, {rc} {rm} {rk} results folders.
TABLE: dict[str, list[Case]] = {
    "qdp_bringup": [
        C("--seed abc", 2, "--seed"), C("--seed -1", 2, "--seed"), C("--seed 4294967296", 2, "--seed"),
        C(["--seed", ""], 2, "--seed"), C("--seed 1.5", 2, "--seed"),
        C("--interactions 0", 2, "--interactions"), C("--interactions -3", 2, "--interactions"),
        C("--interactions x", 2, "--interactions"), C("--interactions 1001", 2, "--interactions"),
        C("--checkpoint {m}", 2, "--checkpoint"), C("--checkpoint {d}", 2, "--checkpoint"),
        C("--checkpoint {pt}", 2, "--checkpoint"), C(["--checkpoint", ""], 2, "--checkpoint"),
        C("--policy-param checkpoint:={m}", 2, "--policy-param"),
        C("--sim-param physics.bogus:=1", 2, "--sim-param"),
        C("--sim-param physics.grid_per_edge:=abc", 2, "--sim-param"),
        C("--sim-param physics.grid_per_edge:=0", 2, "--sim-param"),
        C("--sim-param physics.grid_per_edge", 2, "--sim-param"),
        C("--sim-param :=1", 2, "--sim-param"), C(["--sim-param", "seed:=[1, "], 2, "--sim-param"),
        C("--policy-param nope:=1", 2, "--policy-param"), C("--policy-param target_coverage:=7", 2, "--policy-param"),
        C("--policy-param stop_on_value:=maybe", 2, "--policy-param"),
        C("--profile {m}", 2, "--profile"), C("--profile {d}", 2, "--profile"), C("--profile {y}", 2, "--profile"),
        C("--profile {ly}", 2, "--profile"), C("--profile {bp}", 2, "--profile"), C("--profile {u}", 2, "--profile"),
        C("--checkpoint {u}", 2, "--checkpoint"),
        C("--bag {f}/bag", 2, "--bag"), C("--bag {ro}/bag", 2, "--bag"), C("--bag {d}", 2, "--bag"),
        C(["--bag", ""], 2, "--bag"),
        C("--timeout-s 0", 2, "--timeout-s"), C("--timeout-s -1", 2, "--timeout-s"),
        C("--timeout-s nan", 2, "--timeout-s"),
        C("--timeout-s inf", 2, "--timeout-s"), C("--timeout-s x", 2, "--timeout-s"),
        C("--no-policy --interactions 3", 2, "--interactions"), C("--bogus", 2, "--bogus"), C("--seed", 2, "--seed"),
    ],
    "qdp_bag_repair": [
        C([], 2, "BAG"), C("{m}", 2, "BAG"), C("{f}", 2, "BAG"), C("{eb}", 2, "BAG"), C("{cb}", 2, "BAG"),
        C("{kb}", 2, "BAG"), C([""], 2, "BAG"), C("{kb} --bogus", 2, "--bogus"),
    ],
    "qdp_bag_report": [
        C([], 2, "BAG"), C("{m}", 2, "BAG"), C("{f}", 2, "BAG"), C("{eb}", 2, "BAG"), C("{kb}", 2, "BAG"),
        C("{cb}", 2, "BAG"), C([""], 2, "BAG"), C("{nb}", 2, "BAG"),
        C("{gb} --out {f}/r.png", 2, "--out"), C("{gb} --out {d}", 2, "--out"), C("{gb} --out {ro}/r.png", 2, "--out"),
        C("{gb} --out {out}/r.txt", 2, "--out"), C(["{gb}", "--out", ""], 2, "--out"),
    ],
    "qdp_dds_env": [
        C("--bogus", 2, "--bogus"), C("extra", 2, "extra"),
        C([], 1, "ROS_AUTOMATIC_DISCOVERY_RANGE", ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET"),
        C([], 1, "FASTRTPS_DEFAULT_PROFILES_FILE", FASTRTPS_DEFAULT_PROFILES_FILE="/nonexistent/profile.xml"),
    ],
    "qdp_make_tasks": [
        C("--count 0", 2, "--count"), C("--count -1", 2, "--count"), C("--count x", 2, "--count"),
        C("--sets nope", 2, "--sets"), C("--out-dir {f}", 2, "--out-dir"), C("--out-dir {f}/sub", 2, "--out-dir"),
        C("--out-dir {ro}/tasks", 2, "--out-dir"), C(["--out-dir", ""], 2, "--out-dir"),
        C("--config {m}", 2, "--config"), C("--config {d}", 2, "--config"), C("--config {y}", 2, "--config"),
        C("--config {u}", 2, "--config"), C("--config /dev/null", 2, "--config"),
        C("--config {bs}", 2, "--config"),
    ],
    "qdp_sim_demo": [
        C("--seed -1", 2, "--seed"), C("--seed x", 2, "--seed"), C("--steps 0", 2, "--steps"),
        C("--steps -2", 2, "--steps"), C("--out {f}", 2, "--out"), C("--out {f}/demo", 2, "--out"),
        C("--out {ro}/demo", 2, "--out"), C("--config {ly}", 2, "--config"), C("--config {bs}", 2, "--config"),
    ],
    "qdp_evaluate": [
        C([], 2, "--methods"), C("--methods", 2, "--methods"), C("--methods bogus", 2, "--methods"),
        C(["--methods", ""], 2, "--methods"), C("--methods qdp=", 2, "--methods"),
        C("--methods qdp={m}", 2, "--methods"),
        C("--methods qdp={d}", 2, "--methods"), C("--methods qdp={pt}", 2, "--methods"),
        C("--methods qdp={f}", 2, "--methods"), C("--methods qdp={u}", 2, "--methods"),
        C("--methods qdp={mk}", 2, "--methods"), C("--methods fixed={ck}", 2, "--methods"),
        C("--methods fixed={ck}:x", 2, "--methods"), C("--methods fixed={ck}:0.33", 2, "--methods"),
        C("--methods fixed={ck}:nan", 2, "--methods"), C("--methods mvp={ck}", 2, "--methods"),
        C("--methods mvp={mk}:0.15", 2, "--methods"), C("--methods random random", 2, "--methods"),
        C("--methods qdp={ck} qdp={ckd}", 2, "--methods"), C("--methods random=x", 2, "--methods"),
        C("--methods random --sets bogus", 2, "--sets"), C("--methods random --sets normal normal", 2, "--sets"),
        C(["--methods", "random", "--sets", ""], 2, "--sets"), C("--methods random --sets", 2, "--sets"),
        C("--methods random --count 0", 2, "--count"), C("--methods random --count -1", 2, "--count"),
        C("--methods random --count x", 2, "--count"), C("--methods random --count 1.5", 2, "--count"),
        C("--methods random --count 1000001", 2, "--count"),
        C("--methods random --first-index 999999 --count 2", 2, "--count"),
        C("--methods random --first-index -1", 2, "--first-index"),
        C("--methods random --first-index 1000000", 2, "--first-index"),
        C("--methods random --interactions 0", 2, "--interactions"),
        C("--methods random --interactions -2", 2, "--interactions"),
        C("--methods random --interactions x", 2, "--interactions"),
        C("--methods random --min-move-m -0.1", 2, "--min-move-m"),
        C("--methods random --min-move-m 0.5", 2, "--min-move-m"),
        C("--methods random --min-move-m nan", 2, "--min-move-m"),
        C("--methods random --place-margin-m 0.2", 2, "--place-margin-m"),
        C("--methods random --place-margin-m x", 2, "--place-margin-m"),
        C("--methods random --train-config {m}", 2, "--train-config"),
        C("--methods random --train-config {d}", 2, "--train-config"),
        C("--methods random --train-config {y}", 2, "--train-config"),
        C("--methods random --train-config {ly}", 2, "--train-config"),
        C("--methods random --train-config {u}", 2, "--train-config"),
        C("--methods random --train-config {bs}", 2, "--train-config"),
        C("--methods random --set sim.bogus=1", 2, "--set"), C("--methods random --set bogus.x=1", 2, "--set"),
        C("--methods random --set nodot", 2, "--set"), C("--methods random --set sim.grid_per_edge=abc", 2, "--set"),
        C("--methods random --set action.primitive=nope", 2, "--set"),
        C(["--methods", "random", "--set", "sim.grid_per_edge=[1,"], 2, "--set"),
        C("--methods random --workers 0", 2, "--workers"), C("--methods random --workers -1", 2, "--workers"),
        C("--methods random --workers x", 2, "--workers"),
        C("--methods random --workers 100000 --count 100000", 2, "--workers"),
        C(["--methods", "random", "--ray-address", ""], 2, "--ray-address"),
        C("--methods random --target-coverage 2", 2, "--target-coverage"),
        C("--methods random --target-coverage -0.1", 2, "--target-coverage"),
        C("--methods random --target-coverage nan", 2, "--target-coverage"),
        C("--methods random --stop-q x", 2, "--stop-q"), C("--methods random --stop-q inf", 2, "--stop-q"),
        C("--methods random --stop-q 0", 2, "--stop-q"), C("--methods qdp={ck} --stop-q 0", 2, "--stop-q"),
        C("--methods random --no-self-filter", 2, "--no-self-filter"),
        C("--methods random --out {f}", 2, "--out"), C("--methods random --out {f}/sub", 2, "--out"),
        C("--methods random --out {ro}/eval", 2, "--out"), C(["--methods", "random", "--out", ""], 2, "--out"),
        C("--methods random --bogus", 2, "--bogus"),
    ],
    "qdp_compare": [
        C([], 2, "EVALUATION"), C("{m} {ev}", 2, "EVALUATION"), C("{f} {ev}", 2, "EVALUATION"),
        C("{d} {ev}", 2, "EVALUATION"), C("{ec} {ev}", 2, "holds no episodes"), C("{cc} {ev}", 2, "EVALUATION"),
        C("{ev} {cc}/episodes.csv", 2, "line 2"), C("{u} {ev}", 2, "EVALUATION"), C(["", "{ev}"], 2, "EVALUATION"),
        C("{ev}", 2, "EVALUATION"), C("{ev} {ev}@mvp", 2, "no method starting with 'mvp'"),
        C("{ev} {ev}+{ev}", 2, "evaluates a cloth twice"), C("{ev} vs", 2, "EVALUATION"),
        C("{ev} --moves --short-m 0", 2, "--short-m"), C("{ev} --moves --short-m -1", 2, "--short-m"),
        C("{ev} --moves --short-m 2", 2, "--short-m"), C("{ev} --moves --short-m x", 2, "--short-m"),
        C("{ev} --moves --short-m nan", 2, "--short-m"), C("{ev} --moves --edge-m 0", 2, "--edge-m"),
        C("{ev} --moves --edge-m 0.5", 2, "--edge-m"), C("{ev} --moves --edge-m x", 2, "--edge-m"),
        C("{ev} --moves --sim-config {m}", 2, "--sim-config"), C("{ev} --moves --sim-config {d}", 2, "--sim-config"),
        C("{ev} --moves --sim-config {y}", 2, "--sim-config"), C("{ev} --moves --sim-config {bs}", 2, "--sim-config"),
        C("{ev} --stop-q x", 2, "--stop-q"), C(["{ev}", "--stop-q", ""], 2, "--stop-q"),
        C("{ev} --stop-q 1,nan", 2, "--stop-q"), C("{nq} --stop-q 0", 2, "--stop-q"),
        C("{nq} --executor", 2, "--executor"), C("{ev} --target-coverage 0.9", 2, "--target-coverage"),
        C("{ev} --choose-stop-q", 2, "--choose-stop-q"), C("{ev} --choose-stop-q --target-coverage 2", 2,
                                                           "--target-coverage"),
        C("{ev} --choose-stop-q --moves", 2, "--moves"), C("{ev} {ev} --choose-stop-q", 2, "EVALUATION"),
        C("--pool {ev} {ev}", 2, "--pool"), C("--pool {ev} vs {m}", 2, "EVALUATION"),
        C("--pool vs {ev}", 2, "--pool"), C("--pool {ev} vs {ev} --moves", 2, "--moves"),
        C("{ev} {ev} --bogus", 2, "--bogus"),
    ],
    "qdp_report": [
        C([], 2, "REPORT"), C("bogus", 2, "REPORT"), C("results --bogus", 2, "--bogus"),
        C("results --results {m}", 2, "--results"), C("results --results {f}", 2, "--results"),
        C("results --results {d}", 2, "--results"), C(["results", "--results", ""], 2, "--results"),
        C("results --results {rc}", 2, "--results"), C("results --results {rm}", 2, "--results"),
        C("results --results {rk}", 2, "--results"), C("results --out {f}/results.md", 2, "--out"),
        C("results --out {d}", 2, "--out"), C("results --out {ro}/results.md", 2, "--out"),
        C(["results", "--out", ""], 2, "--out"), C("results --readme {m}", 2, "--readme"),
        C("results --readme {d}", 2, "--readme"), C("results --readme {f}", 2, "--readme"),
        C("results --readme {u}", 2, "--readme"),
    ],
    "qdp_probe_place": [
        C([], 2, "CHECKPOINT"), C("{m}", 2, "CHECKPOINT"), C("{d}", 2, "CHECKPOINT"), C("{f}", 2, "CHECKPOINT"),
        C("{pt}", 2, "CHECKPOINT"), C("{mk}", 2, "MVP has no place-net"), C("{u}", 2, "CHECKPOINT"),
        C([""], 2, "CHECKPOINT"), C("{ck} {cs}", 2, "CHECKPOINT"), C("{ck} --cloths 0", 2, "--cloths"),
        C("{ck} --cloths 51", 2, "--cloths"), C("{ck} --cloths x", 2, "--cloths"), C("{ck} --picks 1", 2, "--picks"),
        C("{ck} --picks 501", 2, "--picks"), C("{ck} --picks -3", 2, "--picks"), C("{ck} --bogus", 2, "--bogus"),
    ],
    "qdp_train": [
        C([], 2, "--run-dir"), C("--run-dir {out}/run --total-env-steps -5", 2, "--total-env-steps"),
        C("--run-dir {out}/run --total-env-steps 0", 2, "--total-env-steps"),
        C("--run-dir {out}/run --total-env-steps x", 2, "--total-env-steps"),
        C("--run-dir {out}/run --workers 0", 2, "--workers"), C("--run-dir {out}/run --workers 1025", 2, "--workers"),
        C("--run-dir {out}/run --workers 1.5", 2, "--workers"), C("--run-dir {f}", 2, "--run-dir"),
        C("--run-dir {f}/run", 2, "--run-dir"), C("--run-dir {ro}/run", 2, "--run-dir"),
        C(["--run-dir", ""], 2, "--run-dir"),
        C("--run-dir {out}/run --resume", 2, "--resume"), C("--run-dir {d} --resume", 2, "--resume"),
        C("--run-dir {cr} --resume", 2, "--resume"), C("--run-dir {cr} --resume --config {bs}", 2, "--config"),
        C("--run-dir {nr} --resume", 2, "records no training config"),
        C("--run-dir {tr} --resume --set bogus.x=1", 2, "--set"),
        C("--run-dir {tr} --resume --config {tc}", 2, "--resume"),
        C("--run-dir {out}/run --init-from {ck}", 2, "--init-from"),
        C("--run-dir {nr} --resume --init-from {ck}", 2, "--init-from"),
        C("--run-dir {out}/run --config {m}", 2, "--config"), C("--run-dir {out}/run --config {d}", 2, "--config"),
        C("--run-dir {out}/run --config {y}", 2, "--config"), C("--run-dir {out}/run --config {ly}", 2, "--config"),
        C("--run-dir {out}/run --config {u}", 2, "--config"), C("--run-dir {out}/run --config {bs}", 2, "--config"),
        C("--run-dir {out}/run --config {ut}", 2, "--config"),
        C("--run-dir {out}/run --set bogus.x=1", 2, "--set"), C("--run-dir {out}/run --set nodot", 2, "--set"),
        C("--run-dir {out}/run --set sdqn.gamma=7", 2, "--set"), C("--run-dir {out}/run --set seed=[1,", 2, "--set"),
        C("--run-dir {out}/run --init-from {m}", 2, "--init-from"),
        C("--run-dir {out}/run --init-from {d}", 2, "--init-from"),
        C("--run-dir {out}/run --init-from {pt}", 2, "--init-from"),
        C("--run-dir {out}/run --init-from {u}", 2, "--init-from"),
        C("--run-dir {out}/run --export {d}", 2, "--export"), C("--run-dir {out}/run --export {f}/p.pt", 2, "--export"),
        C("--run-dir {out}/run --export {ro}/p.pt", 2, "--export"),
        C("--run-dir {out}/run --sim-config {m}", 2, "--sim-config"),
        C("--run-dir {out}/run --sim-config {y}", 2, "--sim-config"),
        C("--run-dir {out}/run --sim-config {bs}", 2, "--sim-config"),
        C(["--run-dir", "{out}/run", "--ray-address", ""], 2, "--ray-address"),
        C("--run-dir {out}/run --bogus", 2, "--bogus"),
    ],
    "qdp_train_offline": [
        C([], 2, "--from-run"), C("--from-run {m} --run-dir {out}/o", 2, "--from-run"),
        C("--from-run {f} --run-dir {out}/o", 2, "--from-run"), C("--from-run {d} --run-dir {out}/o", 2, "--from-run"),
        C("--from-run {nr} --run-dir {out}/o", 2, "replay.npz is missing"),
        C("--from-run {cr} --run-dir {out}/o", 2, "--from-run"),
        C("--from-run {rr} --run-dir {out}/o", 2, "--from-run"),
        C("--from-run {rr}", 2, "--run-dir"), C("--from-run {rr} --run-dir {f}", 2, "--run-dir"),
        C("--from-run {rr} --run-dir {out}/o --updates 0", 2, "--updates"),
        C("--from-run {rr} --run-dir {out}/o --updates x", 2, "--updates"),
        C("--from-run {rr} --run-dir {out}/o --config {y}", 2, "--config"),
        C("--from-run {rr} --run-dir {out}/o --config {m}", 2, "--config"),
        C("--from-run {rr} --run-dir {out}/o --set bogus.x=1", 2, "--set"),
        C("--from-run {rr} --run-dir {out}/o --export {d}", 2, "--export"),
        C("--from-run {rr} --run-dir {out}/o --bogus", 2, "--bogus"),
    ],
    # the nodes' rows: `main([NODE, *argv])` (argv as sys.argv), stopped by QDP_CHECK_ONLY=1 once the parameters
    # are checked (qdp_common.ros.params.parameters_checked)
    "sim_node": [
        C("--ros-args -p physics.grid_per_edge:=0", 2, "physics.grid_per_edge"),
        C("--ros-args -p physics.grid_per_edge:=abc", 2, "physics.grid_per_edge"),
        C("--ros-args -p node.tick_s:=5.0", 2, "node.tick_s"), C("--ros-args -p node.tick_s:=-1", 2, "node.tick_s"),
        C("--ros-args -p with_arm:=maybe", 2, "with_arm"), C("--ros-args -p bogus:=1", 2, "bogus"),
        C("--ros-args -p physics.grid_per_edge", 2, "--ros-args"), C("--ros-args -p :=1", 2, "--ros-args"),
        C("--ros-args --params-file {m}", 2, "--params-file"), C("--ros-args --params-file {d}", 2, "--params-file"),
        C("--ros-args --params-file {y}", 2, "--params-file"), C("--ros-args --params-file {u}", 2, "--params-file"),
        C("--ros-args --params-file {bs}", 2, "bogus_key"), C("--ros-args --params-file {bp}", 2, "bogus_key"),
        C("--ros-args --params-file {ly}", 2, "--ros-args"), C("--bogus", 2, "--bogus"), C("extra", 2, "extra"),
    ],
    "primitives_node": [
        C("--ros-args -p workspace.bogus:=1", 2, "workspace.bogus"),
        C("--ros-args -p gripper.grasp_force_n:=abc", 2, "gripper.grasp_force_n"),
        C("--ros-args -p node.control_period_s:=0", 2, "control_period_s"),
        C("--ros-args -p x", 2, "--ros-args"), C("--ros-args --params-file {y}", 2, "--params-file"),
        C("--ros-args --params-file {m}", 2, "--params-file"), C("--bogus", 2, "--bogus"),
    ],
    "policy_node": [
        C("--ros-args -p max_interactions:=0", 2, "max_interactions"),
        C("--ros-args -p max_interactions:=abc", 2, "max_interactions"),
        C("--ros-args -p bogus:=1", 2, "bogus"), C("--ros-args -p checkpoint:={m}", 2, "checkpoint"),
        C("--ros-args -p checkpoint:={pt}", 2, "checkpoint"),
        C("--ros-args -p camera_calibration:={m}", 2, "camera_calibration"),
        C("--ros-args -p camera_calibration:={y}", 2, "camera_calibration"),
        C("--ros-args --params-file {m}", 2, "--params-file"), C("--bogus", 2, "--bogus"),
    ],
    "camera_node": [
        C("--ros-args -p rate_hz:=0.0", 2, "rate_hz"), C("--ros-args -p rate_hz:=abc", 2, "rate_hz"),
        C("--ros-args -p depth_encoding:=mono8", 2, "depth_encoding"), C("--ros-args -p bogus:=1", 2, "bogus"),
        C("--ros-args -p camera_calibration:={m}", 2, "camera_calibration"),
        C("--ros-args --params-file {y}", 2, "--params-file"), C("--bogus", 2, "--bogus"),
    ],
    "coverage_node": [
        C("--ros-args -p period_s:=-1.0", 2, "period_s"), C("--ros-args -p view_side_px:=8", 2, "view_side_px"),
        C("--ros-args -p robot.joint_prefix:=ur5", 2, "joint_prefix"), C("--ros-args -p bogus:=1", 2, "bogus"),
        C("--ros-args -p camera_calibration:={m}", 2, "camera_calibration"),
        C("--ros-args -p camera_calibration:={y}", 2, "camera_calibration"),
        C("--ros-args --params-file {y}", 2, "--params-file"), C("--bogus", 2, "--bogus"),
    ],
    "recorder_node": [
        C("--ros-args -p image_stride:=0", 2, "image_stride"), C("--ros-args -p image_stride:=abc", 2, "image_stride"),
        C("--ros-args -p image_stride:=2.5", 2, "image_stride"),
        C("--ros-args -p image_period_s:=-1.0", 2, "image_period_s"),
        C("--ros-args -p storage:=nope", 2, "storage"), C("--ros-args -p topics:=[nope]", 2, "nope"),
        C("--ros-args -p bogus:=1", 2, "bogus"), C("--ros-args -p bag_path:={d}", 2, "bag_path"),
        C("--ros-args -p bag_path:={f}/bag", 2, "bag_path"), C("--ros-args -p bag_path:={ro}/bag", 2, "bag_path"),
        C("--ros-args --params-file {m}", 2, "--params-file"), C("--bogus", 2, "--bogus"),
    ],
    "arm_container": [
        C("--sim-param seed", 2, "--sim-param"), C("--primitives-param seed:=1", 2, "seed"),
        C("--sim-param physics.grid_per_edge:=0", 2, "physics.grid_per_edge"),
        C("--primitives-param=workspace.bogus:=1", 2, "workspace.bogus"),
        C("--sim-param :=1", 2, "--sim-param"), C("--ros-args --params-file {m}", 2, "--params-file"),
        C("--ros-args -p x", 2, "--ros-args"), C("--bogus", 2, "--bogus"),
    ],
    "ros2": [
        C("bogus", 2, "bogus"), C("topic pub /x std_msgs/msg/String {data:[} --once", 1, "YAML"),
        C("topic pub /x std_msgs/msg/Nope {} --once", 1, "std_msgs/msg/Nope"),
        C(["topic", "pub", "bad name", "std_msgs/msg/String", "{}", "--once"], 1, "bad name"),
        C(["topic", "pub", "/x", "std_msgs/msg/Int32", "{data: abc}", "--once"], 1, "data"),
        C("topic pub /x std_msgs/msg/String {} -r 0", 2, "--rate"),
        C("topic echo /x std_msgs/msg/Nope", 1, "std_msgs/msg/Nope"),
        C("interface show std_msgs/msg/Nope", 1, "std_msgs/msg/Nope"), C("interface show nope", 1, "nope"),
        C("bag info {m}", 1, "{m}"), C("bag info {f}", 1, "{f}"), C("bag info {cb}", 1, "metadata.yaml"),
        C("bag play {m}", 1, "{m}"), C("bag record -o {f}/sub /x", 1, "{f}/sub"),
        C("bag record -o {d} /x", 1, "{d}"), C("run nope nope", 1, "nope"),
        C("service call /x nope/srv/Nope", 1, "nope/srv/Nope"),
    ],
    "run.sh": [
        C("--checkpoint {m} --out {out}/run", 2, "--checkpoint"), C("--seed abc --out {out}/run", 2, "--seed"),
        C("--interactions 0 --out {out}/run", 2, "--interactions"), C("--out {f}/run", 2, "--out"),
        C("--bogus", 2, "--bogus"), C("--seed", 2, "--seed"), C("--out {ro}/run", 2, "--out"),
        C("--sim-param physics.bogus:=1 --out {out}/run", 2, "--sim-param"),
    ],
    "test.sh": [C("tests/no_such_test.py", 2, "tests/no_such_test.py"), C("tests/nope.py::test_x", 2, "tests/nope.py")],
    "setup.sh": [C("--force", 2, "--force"), C("extra", 2, "extra")],
}
DEFAULT_SHELL_ROWS = {"run.sh": 4, "test.sh": 1, "setup.sh": 1}
"""Shell rows run in the default test run (each pays scripts/setup.sh's no-op check); all of them in CI."""
NOISE = ("pybullet build time:",)
"""Lines native code prints on stderr on import (pybullet's build time), not the command's."""


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    base = tmp_path_factory.mktemp("bad_input")
    (base / "file").write_text("x")
    (base / "dir").mkdir()
    (base / "empty_bag").mkdir()
    (base / "corrupt.yaml").write_text("sim_node: [unclosed\n")
    (base / "list.yaml").write_text("- a\n- b\n")
    (base / "corrupt.pt").write_bytes(b"not a torch file")
    (base / "bad_sim.yaml").write_text("sim_node:\n  ros__parameters:\n    bogus_key: 1\n")
    (base / "bad_profile.yaml").write_text("sim_node:\n  ros__parameters:\n    physics:\n      bogus_key: 1\n")
    (base / "killed").mkdir()
    (base / "killed" / "killed_0.mcap").write_bytes(b"garbage, not MCAP")
    (base / "complete").mkdir()
    (base / "complete" / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    ro = base / "ro"
    ro.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)],
                             capture_output=True).returncode == 0
    _write_bags(base)
    values = {"gb": base / "good_bag", "nb": base / "no_goal_bag", "u": Path("/proc/self/mem"),
              "f": base / "file", "d": base / "dir", "m": base / "missing", "ro": ro if mounted else None,
              "y": base / "corrupt.yaml", "ly": base / "list.yaml", "pt": base / "corrupt.pt",
              "bs": base / "bad_sim.yaml", "bp": base / "bad_profile.yaml", "kb": base / "killed",
              "cb": base / "complete", "eb": base / "empty_bag", "base": base, **_policy_files(base)}
    values |= _train_files(base, values["ck"], values["mk"])
    yield {k: (str(v) if v is not None else "") for k, v in values.items()}
    if mounted:
        subprocess.run(["umount", str(ro)], check=False)


def _write_bags(base: Path) -> None:
    """A recorded run of one goal (tests/test_bringup_report.py's) and a complete bag without goals."""
    from test_bringup_report import _write_bag

    from qdp_bringup.core.bag import BagWriter

    _write_bag(base / "good_bag")
    writer = BagWriter(base / "no_goal_bag")
    writer.add_topic("/episode", "qdp_interfaces/msg/EpisodeState")
    writer.close()


def _policy_files(base: Path) -> dict[str, Path]:
    """{ck} a small untrained QDP checkpoint, {ckd} a copy of the same name in another folder, {cs} one whose net
    sees 64 px images, {mk} an MVP checkpoint; {ev} an evaluation (episodes.csv with q_values, moves.csv), {nq} one
    without q_values or moves.csv, {ec} an episodes.csv of no episodes, {cc} one with a corrupt line; {rc} a
    results folder with corrupt rows.yaml, {rm} one naming an evaluation that is not there, {rk} one without
    evaluations or claims."""
    import dataclasses
    import shutil

    import numpy as np

    from qdp_policy.core.checkpoint import save_checkpoint
    from qdp_policy.core.episodes import EPISODE_COLUMNS, MOVE_COLUMNS, Episode
    from qdp_policy.core.inference import write_untrained_checkpoint
    from qdp_policy.core.mvp import MvpConfig, MvpNet
    from qdp_policy.core.nets import NetConfig
    from qdp_policy.core.train_config import TrainConfig
    from qdp_policy.tools.eval_outputs import summarise, write_outputs

    small = NetConfig(channels=(4, 8), crop_channels=(4,), theta_hidden=16)
    ck = write_untrained_checkpoint(base / "tiny_qdp.pt", net_config=small)
    (base / "dup").mkdir()
    ckd = Path(shutil.copy(ck, base / "dup" / ck.name))
    cs = write_untrained_checkpoint(base / "tiny_qdp_64.pt", net_config=dataclasses.replace(small, image_side_px=64))
    cfg = dataclasses.replace(TrainConfig(), method="mvp", mvp=MvpConfig(channels=(4, 8), rotations=2, scales=(1.0,)))
    mk = save_checkpoint(base / "tiny_mvp.pt", net_state=MvpNet(cfg.mvp).state_dict(), net_config=cfg.net,
                         action=cfg.action.spec(cfg.primitives()), train_config=cfg.to_dict())
    move = {k: 0.01 for k in MOVE_COLUMNS} | {"step": 1, "grasp": 1, "failure": "", "home_failure": "", "rejected": ""}
    episodes = [Episode("qdp(x)", "normal", i, np.array([0.3, 0.5]), np.array([[0.5, 0.0, 0.6, 0.0]]),
                        np.array([0.4]), np.array([0.2]), grasps=1, wall_s=1.0, moves=(move,)) for i in range(2)]
    write_outputs(base / "eval", episodes, summarise(episodes), "# an evaluation")
    texts = {"no_q/episodes.csv": "method,set,index,coverages\nqdp(x),normal,0,0.3 0.5\n",
             "no_episodes/episodes.csv": ",".join(EPISODE_COLUMNS) + "\n",
             "corrupt_csv/episodes.csv": "method,set,index,coverages\nqdp(x),normal,zero,0.3\n",
             "results_corrupt/rows.yaml": "evaluations: [unclosed\n",
             "results_missing/rows.yaml": "evaluations:\n  gone:\n    title: gone\nclaims: []\nset_order: [normal]\n",
             "results_no_keys/rows.yaml": "intro: no evaluations, no claims\n"}
    for name, text in texts.items():
        (base / name).parent.mkdir()
        (base / name).write_text(text)
    return {"ck": ck, "ckd": ckd, "cs": cs, "mk": mk, "ev": base / "eval", "nq": base / "no_q",
            "ec": base / "no_episodes", "cc": base / "corrupt_csv", "rc": base / "results_corrupt",
            "rm": base / "results_missing", "rk": base / "results_no_keys"}


def _train_files(base: Path, checkpoint: Path, mvp: Path) -> dict[str, Path]:
    """qdp_train's and qdp_train_offline's: {cr} a run directory whose checkpoint.pt and replay.npz are corrupt,
    {nr} one with a checkpoint (recording no config) and no replay, {rr} one with a checkpoint and a corrupt
    replay, {tr} one with the MVP checkpoint (its config recorded; {tc}, config/train.yaml, trains another network),
    {ut} a training YAML with an unknown key."""
    import shutil

    runs = {"cr": base / "run_corrupt", "nr": base / "run_no_replay", "rr": base / "run_bad_replay",
            "tr": base / "run_mvp"}
    for run in runs.values():
        run.mkdir()
    (runs["cr"] / "checkpoint.pt").write_bytes(b"not a torch file")
    for key in ("cr", "rr"):
        (runs[key] / "replay.npz").write_bytes(b"not an npz file")
    for key in ("nr", "rr"):
        shutil.copy(checkpoint, runs[key] / "checkpoint.pt")
    shutil.copy(mvp, runs["tr"] / "checkpoint.pt")
    (base / "unknown_train.yaml").write_text("qdp_train:\n  ros__parameters:\n    bogus_key: 1\n")
    return {**runs, "ut": base / "unknown_train.yaml", "tc": REPO / "config" / "train.yaml"}


def _node_argv(entry: str, argv: list[str]) -> list[str]:
    """A node's main(argv) takes the command line as sys.argv has it: the program first."""
    return [entry, *argv] if ".ros." in console_scripts()[entry] else argv


def _fill(case: Case, files: dict[str, str], out: Path) -> tuple[list[str], str]:
    values = {**files, "out": str(out)}
    if any("{ro}" in a for a in case.argv) and not files["ro"]:
        pytest.skip("no read-only tmpfs could be mounted here (needs root)")
    def fill(text: str) -> str:  # only the placeholders: YAML braces stay as they are
        return re.sub(r"\{(\w+)\}", lambda m: values.get(m.group(1), m.group(0)), text)

    return [fill(a) for a in case.argv], fill(case.names)


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """{relative path: (size, mtime_ns)} of everything under root (a directory shows with size -1)."""
    if not root.exists():
        return {}
    return {str(p.relative_to(root)): (-1 if p.is_dir() else p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if not p.is_mount() and p.name != "ro"}


def _main(entry: str) -> Callable[[list[str]], int]:
    module, func = console_scripts()[entry].split(":")
    return getattr(importlib.import_module(module), func)


COUNTS = {"rows": 0, "tracebacks": 0, "partial outputs": 0}


def assert_refused(entry: str, rc: int, err: str, case: Case, names: str) -> None:
    COUNTS["rows"] += 1
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith(NOISE)]
    COUNTS["tracebacks"] += "Traceback" in err
    assert "Traceback" not in err, f"{entry} {case.argv}: a traceback:\n{err}"
    assert rc == case.code, f"{entry} {case.argv}: exit code {rc}, expected {case.code}; stderr:\n{err}"
    if entry == "ros2" and rc == 2:  # ros2cli's usage errors are argparse's: usage lines, then the error line
        lines = lines[-1:]
    assert len(lines) == 1, f"{entry} {case.argv}: expected one stderr line, got:\n{err}"
    assert names in lines[0], f"{entry} {case.argv}: the line does not name {names!r}: {lines[0]}"
    if entry != "ros2":
        assert ": error: " in lines[0], lines[0]


def _python_rows() -> list[tuple[str, Case]]:
    return [(e, c) for e, cases in TABLE.items() if not e.endswith(".sh") for c in cases]


def _shell_rows(default: bool) -> list[tuple[str, Case]]:
    """The shell rows of the default run, or (default=False) the others."""
    return [(e, c) for e, cases in TABLE.items() if e.endswith(".sh")
            for c in (cases[:DEFAULT_SHELL_ROWS[e]] if default else cases[DEFAULT_SHELL_ROWS[e]:])]


def _row_id(row: tuple[str, Case]) -> str:
    return f"{row[0]}:{' '.join(row[1].argv) or '(none)'}"


def test_every_entry_point_has_a_table_entry() -> None:
    found = set(console_scripts()) | set(shell_scripts())
    missing = sorted(found - set(TABLE) - set(PENDING) - set(NOT_COMMANDS))
    assert not missing, f"entry points without bad-input rows (add them to TABLE): {missing}"
    stale = sorted((set(TABLE) | set(PENDING) | set(NOT_COMMANDS)) - found)
    assert not stale, f"rows or PENDING entries for entry points that do not exist: {stale}"
    assert not set(TABLE) & set(PENDING), "an entry point with rows is not pending"
    print(f"\n[bad-input] {len(found)} entry points: {len(TABLE)} with {sum(map(len, TABLE.values()))} rows, "
          f"{len(PENDING)} pending, {len(NOT_COMMANDS)} not commands")


@pytest.mark.parametrize("row", _python_rows(), ids=_row_id)
def test_a_bad_argument_is_refused_in_one_line(row: tuple[str, Case], files: dict[str, str], tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    entry, case = row
    out = tmp_path / "out"
    out.mkdir()
    argv, names = _fill(case, files, out)
    monkeypatch.chdir(out)
    monkeypatch.setenv("QDP_CHECK_ONLY", "1")
    monkeypatch.setenv("QDP_ROS2CLI", "1")
    monkeypatch.delenv("QDP_DEBUG", raising=False)
    for key, value in case.env.items():
        monkeypatch.setenv(key, value)
    before, shared = snapshot(out), snapshot(Path(files["base"]))
    err, stdout = io.StringIO(), io.StringIO()
    with redirect_stderr(err), redirect_stdout(stdout):
        try:
            rc = _main(entry)(_node_argv(entry, argv))
        except SystemExit as exc:  # ros2's argparse usage errors exit as ros2cli's do
            rc = exc.code
    assert_refused(entry, rc, err.getvalue(), case, names)
    partial = snapshot(out) != before or snapshot(Path(files["base"])) != shared
    COUNTS["partial outputs"] += partial
    assert not partial, f"{entry} {argv} changed the output directory"


def _run_shell(entry: str, argv: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["bash", str(REPO / "scripts" / entry), *argv], capture_output=True, text=True,
                          timeout=300, env={**os.environ, **env}, cwd=REPO)


@pytest.mark.parametrize("row", _shell_rows(default=True), ids=_row_id)
def test_a_shell_script_refuses_a_bad_argument_in_one_line(row: tuple[str, Case], files: dict[str, str],
                                                           tmp_path: Path) -> None:
    _check_shell_row(row, files, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("row", _shell_rows(default=False), ids=_row_id)
def test_a_shell_script_refuses_a_bad_argument_in_one_line_all_rows(row: tuple[str, Case], files: dict[str, str],
                                                                    tmp_path: Path) -> None:
    _check_shell_row(row, files, tmp_path)


def _check_shell_row(row: tuple[str, Case], files: dict[str, str], tmp_path: Path) -> None:
    entry, case = row
    out = tmp_path / "out"
    out.mkdir()
    argv, names = _fill(case, files, out)
    before, repo_outputs = snapshot(out), snapshot(REPO / "outputs" / "run")
    proc = _run_shell(entry, argv, case.env)
    assert_refused(entry, proc.returncode, proc.stderr, case, names)
    assert snapshot(out) == before and snapshot(REPO / "outputs" / "run") == repo_outputs, "output changed"


def _sample() -> list[tuple[str, Case]]:
    """Three rows per Python entry point, through the installed console scripts."""
    return [(e, c) for e, cases in TABLE.items() if not e.endswith(".sh") for c in cases[:3]]


@pytest.mark.slow
@pytest.mark.parametrize("row", _sample(), ids=_row_id)
def test_the_installed_console_script_refuses_a_bad_argument(row: tuple[str, Case], files: dict[str, str],
                                                             tmp_path: Path) -> None:
    entry, case = row
    out = tmp_path / "out"
    out.mkdir()
    argv, names = _fill(case, files, out)
    before = snapshot(out)
    env = {**os.environ, "QDP_CHECK_ONLY": "1", "QDP_ROS2CLI": "1", **case.env}
    env.pop("QDP_DEBUG", None)
    proc = subprocess.run([str(VENV_BIN / entry), *argv], capture_output=True, text=True, timeout=120, env=env,
                          cwd=out)
    assert_refused(entry, proc.returncode, proc.stderr, case, names)
    assert snapshot(out) == before


def test_check_only_accepts_valid_arguments_and_starts_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """The hook the table relies on: valid arguments pass, the command stops before any work (no bag made)."""
    from qdp_bringup.core import launch

    monkeypatch.setenv("QDP_CHECK_ONLY", "1")
    bag = tmp_path / "bag"
    assert launch.main(["--seed", "3", "--interactions", "2", "--bag", str(bag), "--sim-param",
                        "physics.grid_per_edge:=8", "--policy-param", "stop_on_value:=false"]) == 0
    assert "arguments checked" in capsys.readouterr().out and not bag.exists()


def test_debug_keeps_the_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    from qdp_common import cli

    @cli.entry_point("demo")
    def main(argv: list[str] | None = None) -> int:
        raise cli.RunError("it broke")

    assert main([]) == 1
    monkeypatch.setenv("QDP_DEBUG", "1")
    with pytest.raises(cli.RunError):
        main([])


def test_staged_output_leaves_nothing_on_failure_and_appears_whole(tmp_path: Path) -> None:
    from qdp_common import cli

    final = tmp_path / "a" / "b" / "results.csv"
    with pytest.raises(KeyboardInterrupt), cli.staged(final) as partial:
        partial.write_text("half")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == [], "the parents made for it are gone too"
    with cli.staged(final) as partial:
        partial.write_text("whole")
        assert not final.exists()
    assert final.read_text() == "whole" and sorted(p.name for p in final.parent.iterdir()) == ["results.csv"]
    run = tmp_path / "run"
    with pytest.raises(RuntimeError), cli.staged(run, directory=True) as partial:
        (partial / "config.yaml").write_text("x")
        raise RuntimeError("training failed")
    assert not run.exists(), "no run directory holding only a config"


# ---- property-based fuzz of argument lists

FUZZ_DEFAULT = 40
FUZZ_CI = 1000


def _tokens(files: dict[str, str], out: str) -> list[str]:
    paths = [files[k] for k in ("f", "d", "m", "y", "ly", "pt", "kb", "cb", "eb", "gb", "nb")]
    paths += [f"{files['f']}/x", out, f"{out}/new", f"{out}/r.png", f"{out}/new/r.png", ""]
    return paths + ["0", "1", "-1", "3", "1001", "abc", "nan", "inf", "1e9", "0.5", "--", "-", "seed:=1",
                    "physics.grid_per_edge:=8", "physics.grid_per_edge:=0", "bogus:=1", "stop_on_value:=false",
                    "target_coverage:=2", ":=", "x", "--bogus", "--help-not"]


FLAGS = {"qdp_bringup": ["--seed", "--interactions", "--checkpoint", "--bag", "--profile", "--sim-param",
                         "--policy-param", "--timeout-s", "--no-policy", "--separate-arm"],
         "qdp_bag_report": ["--out"],
         "qdp_evaluate": ["--methods", "--sets", "--count", "--first-index", "--interactions", "--min-move-m",
                          "--place-margin-m", "--train-config", "--set", "--with-arm", "--no-self-filter", "--workers",
                          "--ray-address", "--target-coverage", "--stop-q", "--out"],
         "qdp_compare": ["--moves", "--short-m", "--edge-m", "--stop-q", "--choose-stop-q", "--target-coverage",
                         "--executor", "--pool", "--sim-config"],
         "qdp_train": ["--run-dir", "--config", "--sim-config", "--resume", "--set", "--total-env-steps", "--workers",
                       "--export", "--init-from", "--ray-address"]}


def _policy_tokens(files: dict[str, str]) -> list[str]:
    """Values qdp_evaluate's and qdp_compare's arguments take, good and bad."""
    ck, mk, ev = files["ck"], files["mk"], files["ev"]
    return ["random", "scripted", f"qdp={ck}", f"fixed={ck}:0.5", f"fixed={ck}:0.33", f"mvp={mk}", f"mvp={mk}:0.1",
            f"qdp={files['pt']}", f"qdp={mk}", "qdp=", "normal", "towel", "train", "tablecloth", "0.02", "0.95",
            "sim.grid_per_edge=8", "sim.bogus=1", "bogus.x=1", "action.primitive=drag", ev, f"{ev}@qdp", f"{ev}@mvp",
            f"{ev}+{ev}", files["nq"], files["ec"], files["cc"], "vs", "-2,0", "1,x"]


def _leading(entry: str, files: dict[str, str]) -> list[list[str]]:
    """The arguments an entry point's lists start with, in part of the examples (its positionals, --methods)."""
    if entry == "qdp_bag_report":
        return [[files[k]] for k in ("gb", "nb", "cb", "kb", "eb", "m", "f")]
    if entry == "qdp_compare":
        return [[files[k]] for k in ("ev", "nq", "ec", "cc", "m", "f")]
    if entry == "qdp_train":
        return [["--run-dir", files[k]] for k in ("m", "tr", "nr", "cr", "d", "f")]
    if entry == "qdp_evaluate":
        return [["--methods", m] for m in ("random", "scripted", f"qdp={files['ck']}", f"fixed={files['ck']}:0.2",
                                           f"mvp={files['mk']}", f"qdp={files['m']}")]
    return []


def _fuzz(entry: str, examples: int, files: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> None:
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    out = tmp_path_factory.mktemp(f"fuzz_{entry}")
    tokens = _tokens(files, str(out)) + (_policy_tokens(files) if entry in ("qdp_evaluate", "qdp_compare") else [])
    if entry == "qdp_train":
        tokens += [files[k] for k in ("ck", "mk", "cr", "nr", "tr", "ut", "tc", "bs")] + [
            "total_env_steps=0", "sdqn.gamma=7", "workers=1", "method=mvp", "net.architecture=f2f", "seed=[1,"]
    flags = FLAGS[entry]
    chunk = (st.tuples(st.sampled_from(flags), st.sampled_from(tokens)).map(list)  # a flag and a value
             | st.sampled_from(flags + tokens).map(lambda t: [t]) | st.text(max_size=8).map(lambda t: [t]))
    rest = st.lists(chunk, max_size=5).map(lambda chunks: [t for c in chunks for t in c])
    leading = _leading(entry, files)
    argv_strategy = st.tuples(st.sampled_from(leading), rest).map(lambda b: [*b[0], *b[1]]) | rest if leading else rest
    counts = {"examples": 0, "exit 0": 0, "exit 1": 0, "exit 2": 0, "tracebacks": 0, "partial outputs": 0}
    main = _main(entry)
    before, shared = snapshot(out), snapshot(Path(files["base"]))

    @settings(max_examples=examples, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(argv_strategy)
    def run(argv: list[str]) -> None:
        err = io.StringIO()
        with redirect_stderr(err), redirect_stdout(io.StringIO()):
            rc = main(argv)
        counts["examples"] += 1
        counts[f"exit {rc}"] = counts.get(f"exit {rc}", 0) + 1
        counts["tracebacks"] += "Traceback" in err.getvalue()
        assert "Traceback" not in err.getvalue(), (argv, err.getvalue())
        assert rc in (0, 1, 2), (argv, rc, err.getvalue())
        lines = [line for line in err.getvalue().splitlines() if line.strip()]
        assert rc == 0 or len(lines) == 1, (argv, err.getvalue())
        changed = snapshot(out) != before or snapshot(Path(files["base"])) != shared
        counts["partial outputs"] += changed
        assert not changed, f"{argv} changed the output directory"

    old = os.getcwd()
    os.chdir(out)
    env = {k: os.environ.get(k) for k in ("QDP_CHECK_ONLY", "QDP_DEBUG")}
    os.environ["QDP_CHECK_ONLY"] = "1"
    os.environ.pop("QDP_DEBUG", None)
    try:
        run()
    finally:
        os.chdir(old)
        for key, value in env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        print(f"\n[fuzz] {entry}: {counts}")
    assert counts["examples"] >= examples * 0.9


@pytest.mark.parametrize("entry", sorted(FLAGS))
def test_fuzzed_argument_lists_end_in_0_1_or_2_without_traceback(entry: str, files: dict[str, str],
                                                                  tmp_path_factory: pytest.TempPathFactory) -> None:
    _fuzz(entry, FUZZ_DEFAULT, files, tmp_path_factory)


@pytest.mark.slow
@pytest.mark.parametrize("entry", sorted(FLAGS))
def test_fuzzed_argument_lists_end_in_0_1_or_2_without_traceback_ci(entry: str, files: dict[str, str],
                                                                     tmp_path_factory: pytest.TempPathFactory) -> None:
    _fuzz(entry, FUZZ_CI, files, tmp_path_factory)


def test_zz_print_the_counts() -> None:
    """The table's totals (this module's rows run before it)."""
    print(f"\n[bad-input] table rows checked: {COUNTS['rows']}, tracebacks: {COUNTS['tracebacks']}, "
          f"partial outputs: {COUNTS['partial outputs']}")
    assert COUNTS["tracebacks"] == 0 and COUNTS["partial outputs"] == 0
