"""models/ holds exactly the checkpoints models/README.md lists, with the sha256 it gives, each recording the
training config its last training command produces; and the training overlays under config/ name only what
differs from their base and load to the configs their checkpoints recorded."""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import re
import shlex
from pathlib import Path

import pytest
import yaml

from qdp_common.config import flatten

REPO = Path(__file__).resolve().parents[1]
MODELS = REPO / "models"


def manifest_rows() -> list[dict[str, str]]:
    """The rows of models/README.md's table, keyed by its header cells."""
    lines = [line for line in (MODELS / "README.md").read_text().splitlines() if line.startswith("|")]
    header = [cell.strip() for cell in lines[0].strip("|").split("|")]
    rows = [[cell.strip() for cell in line.strip("|").split("|")] for line in lines[2:]]
    assert all(len(row) == len(header) for row in rows), "a manifest row has the wrong number of cells"
    return [dict(zip(header, row)) for row in rows]


def training_commands(cell: str) -> list[list[str]]:
    commands = [shlex.split(c)[1:] for c in re.findall(r"`([^`]+)`", cell) if c.startswith("qdp_train ")]
    assert commands, f"no `qdp_train ...` command in {cell!r}"
    return commands


def last_training_command(cell: str) -> list[str]:
    return training_commands(cell)[-1]


def command_arguments(argv: list[str]) -> argparse.Namespace:
    """A checkpoint's `qdp_train` command: its recipe is one --config overlay; the rest says where the run goes,
    what it starts from, how long it runs and where it is exported (argparse exits on any other option)."""
    parser = argparse.ArgumentParser(prog="qdp_train")
    parser.add_argument("--config", type=Path, required=True)
    parser.add_argument("--run-dir", type=Path, required=True)
    parser.add_argument("--init-from", type=Path)
    parser.add_argument("--total-env-steps", type=int)
    parser.add_argument("--export", type=Path)
    return parser.parse_args(argv)


def config_of_command(argv: list[str]):
    """The TrainConfig a checkpoint's `qdp_train` command line trains with (its --config and --total-env-steps)."""
    from qdp_policy.core.train_config import load_train_config

    args = command_arguments(argv)
    steps = [] if args.total_env_steps is None else [f"total_env_steps={args.total_env_steps}"]
    return load_train_config(REPO / args.config, steps)


def test_models_holds_exactly_the_manifest_files_with_their_sha256() -> None:
    rows = manifest_rows()
    listed = {row["file"].strip("`"): row["sha256"].strip("`") for row in rows}
    present = {p.name for p in MODELS.iterdir() if p.name != "README.md"}
    assert present == set(listed), f"not in the manifest: {present - set(listed)}; missing: {set(listed) - present}"
    for name, sha in listed.items():
        assert hashlib.sha256((MODELS / name).read_bytes()).hexdigest() == sha, f"models/{name}: sha256 differs"


@pytest.mark.parametrize("row", manifest_rows(), ids=lambda row: row["file"].strip("`"))
def test_each_checkpoint_records_the_config_of_its_training_command(row: dict[str, str]) -> None:
    from qdp_policy.core.checkpoint import load_checkpoint
    from qdp_policy.core.train_config import recorded_train_config

    path = MODELS / row["file"].strip("`")
    cfg = config_of_command(last_training_command(row["training commands"]))
    assert recorded_train_config(path) == cfg
    steps, updates = (int(part.replace(" ", "")) for part in row["env steps / updates"].split("/"))
    counters = load_checkpoint(path)["counters"]
    assert (counters["env_steps"], counters["updates"]) == (steps, updates)
    # a run stopped before its total says so in the manifest (`stopped at N of its M steps`)
    stopped = f"stopped at {steps:,} of its {cfg.total_env_steps:,} steps".replace(",", " ")
    assert cfg.total_env_steps == steps or stopped in row["training commands"], stopped
    assert row["method"].lower() == cfg.method
    assert row["primitive: learnt parameter"].startswith(f"{cfg.action.primitive}:")
    grid = re.match(r"(\d+) x \1, ([\d.]+) ms, ([\d.]+) cm", row["training physics (grid, dt, grasp radius)"])
    assert grid, row["training physics (grid, dt, grasp radius)"]
    assert (cfg.sim.grid_per_edge, cfg.sim.time_step_s, cfg.sim.grasp_radius_m) == pytest.approx(
        (int(grid[1]), float(grid[2]) / 1000, float(grid[3]) / 100))


@pytest.mark.parametrize("row", manifest_rows(), ids=lambda row: row["file"].strip("`"))
def test_each_checkpoints_commands_are_one_overlay_and_where_the_run_goes(row: dict[str, str]) -> None:
    """Every command of a checkpoint (a continued run names two) takes its recipe from one --config file and
    nothing else: no --set, no --workers."""
    for argv in training_commands(row["training commands"]):
        args = command_arguments(argv)
        assert (REPO / args.config).is_file(), args.config
        assert yaml.safe_load((REPO / args.config).read_text()).get("base"), f"{args.config} is not an overlay"


def test_a_command_with_another_option_is_refused_by_the_manifest_check() -> None:
    with pytest.raises(SystemExit):
        command_arguments(["--config", "config/train_drag.yaml", "--run-dir", "r", "--set", "seed=1"])


OVERLAYS = sorted(p.name for p in (REPO / "config").glob("train_*.yaml"))


def test_the_overlays_are_the_recipes_the_docs_name() -> None:
    assert {"train_8x8.yaml", "train_deploy.yaml", "train_drag.yaml", "train_drag_s2.yaml", "train_mvp.yaml",
            "train_mvp_drag.yaml", "train_paper.yaml"} <= set(OVERLAYS)


@pytest.mark.parametrize("name", OVERLAYS)
def test_an_overlay_names_only_what_differs_from_its_base(name: str) -> None:
    doc = yaml.safe_load((REPO / "config" / name).read_text())
    base = yaml.safe_load((REPO / "config" / doc["base"]).read_text())["qdp_train"]["ros__parameters"]
    base_leaves = flatten(base)
    for key, value in flatten(doc["qdp_train"]["ros__parameters"]).items():
        assert base_leaves.get(key, object()) != value, f"config/{name}: {key} repeats {doc['base']}'s value"


def test_the_overlays_load_to_the_configs_their_checkpoints_recorded() -> None:
    from qdp_policy.core.train_config import TrainConfig, load_train_config, recorded_train_config

    assert load_train_config() == TrainConfig(), "config/train.yaml and TrainConfig's defaults disagree"
    assert recorded_train_config(MODELS / "qdp_policy.pt") == load_train_config(REPO / "config" / "train_8x8.yaml")
    # the drag overlays give what the --set flags they replace gave
    drag = ["action.primitive=drag", "action.parameter=duration_s", "epsilon_decay_env_steps=600",
            "sdqn.reward=coverage_change", "workers=1", "checkpoint_every_env_steps=50"]
    assert load_train_config(REPO / "config" / "train_drag.yaml") == load_train_config(None, drag)
    mvp = load_train_config(REPO / "config" / "train_mvp.yaml", ["mvp.theta_value=12", *drag, "total_env_steps=1000"])
    assert recorded_train_config(MODELS / "mvp_drag_delta_t12_1k.pt") == mvp == load_train_config(
        REPO / "config" / "train_mvp_drag.yaml", ["total_env_steps=1000"])
    paper = load_train_config(REPO / "config" / "train_paper.yaml")
    assert (paper.total_env_steps, paper.net.channels, paper.sim.grid_per_edge) == (40000, (32, 64, 128, 256, 512), 16)
    assert dataclasses.replace(paper, total_env_steps=3000) != load_train_config()


def test_an_overlay_loop_and_a_bad_base_are_errors_naming_the_file(tmp_path: Path) -> None:
    from qdp_common.config import ConfigError
    from qdp_policy.core.train_config import load_train_config

    body = "qdp_train:\n  ros__parameters:\n    seed: 1\n"
    (tmp_path / "a.yaml").write_text("base: b.yaml\n" + body)
    (tmp_path / "b.yaml").write_text("base: a.yaml\n" + body)
    with pytest.raises(ConfigError, match=r"'base' files form a loop"):
        load_train_config(tmp_path / "a.yaml")
    (tmp_path / "c.yaml").write_text("base: 3\n" + body)
    with pytest.raises(ConfigError, match=r"c.yaml: 'base' must name a YAML file"):
        load_train_config(tmp_path / "c.yaml")
    (tmp_path / "d.yaml").write_text("base: missing.yaml\n" + body)
    with pytest.raises(ConfigError, match=r"missing.yaml: cannot read config file"):
        load_train_config(tmp_path / "d.yaml")


def test_a_configured_theta_count_that_disagrees_with_the_action_is_an_error_naming_both(tmp_path: Path) -> None:
    """net.num_theta derives from the action (config/train.yaml leaves it out): a value that disagrees is refused,
    one that agrees is accepted, and every shipped checkpoint, which records it, loads with its own."""
    from qdp_common.config import ConfigError
    from qdp_policy.core.checkpoint import load_checkpoint
    from qdp_policy.core.train_config import load_train_config, recorded_train_config

    assert "num_theta" not in yaml.safe_load((REPO / "config" / "train.yaml").read_text())[
        "qdp_train"]["ros__parameters"]["net"]
    assert load_train_config(REPO / "config" / "train_drag.yaml").net.num_theta == 6
    assert load_train_config(None, ["net.num_theta=5"]).net.num_theta == 5
    with pytest.raises(ConfigError, match=r"num_theta = 5 disagrees with the action \(drag learning duration_s: 6 "
                                          r"values \[10.0, 11.0, 12.0, 13.0, 14.0, 15.0\]\).*set it to 6"):
        load_train_config(REPO / "config" / "train_drag.yaml", ["net.num_theta=5"])
    overlay = tmp_path / "k3.yaml"
    overlay.write_text(f"base: {REPO / 'config' / 'train.yaml'}\nqdp_train:\n  ros__parameters:\n    net:\n"
                       f"      num_theta: 3\n")
    with pytest.raises(ConfigError, match=r"k3.yaml \[qdp_train\].net: num_theta = 3 disagrees .*5 values"):
        load_train_config(overlay)
    for path in sorted(MODELS.glob("*.pt")):
        assert recorded_train_config(path).net.num_theta == load_checkpoint(path)["net_config"].num_theta
