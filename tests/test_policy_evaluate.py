"""qdp_evaluate (qdp_policy.tools.evaluate, the loop in qdp_policy.core.evaluation): the paper's protocol is
deterministic for a seed and writes its tables."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from qdp_policy.core.evaluation import EVAL_SETS
from qdp_policy.tools.evaluate import evaluate, main


def test_evaluation_is_deterministic_for_a_seed_and_writes_its_tables(tmp_path: Path) -> None:
    first = evaluate(["random"], ["towel"], count=1, interactions=1, out=tmp_path / "a")
    again = evaluate(["random"], ["towel"], count=1, interactions=1, out=tmp_path / "b")
    assert repr(first) == repr(again)  # repr: one cloth's standard error is NaN, which == never matches
    row = first[0]
    assert row["set"] == "towel" and row["method"] == "random" and row["episodes"] == 1
    assert np.isnan(row["improvement_se"])  # one cloth: no standard error, and results.md prints none
    assert "| improvement ± SE |" in (tmp_path / "a" / "results.md").read_text()
    assert 0.0 < row["max_coverage_mean"] <= 1.2 and row["improvement_mean"] >= 0.0
    for name in ("results.md", "results.csv", "episodes.csv", "coverage.png"):
        assert (tmp_path / "a" / name).stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"], "no partial sibling left behind"
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["coverage.png", "episodes.csv", "moves.csv",
                                                                  "results.csv", "results.md"]
    episodes = {}
    for run in ("a", "b"):
        with open(tmp_path / run / "episodes.csv") as f:
            episodes[run] = list(csv.DictReader(f))
    assert len(episodes["a"]) == 1
    # the pick and place of every interaction is recorded, (pick x, pick y, place x, place y) in metres,
    # and is the same for the same seed
    actions = [tuple(map(float, a.split(","))) for a in episodes["a"][0]["actions"].split()]
    assert len(actions) == len(episodes["a"][0]["thetas"].split()) == 1
    assert all(len(a) == 4 and all(abs(v) < 2.0 for v in a) for a in actions)
    assert actions[0][:2] != actions[0][2:]
    assert episodes["a"][0]["actions"] == episodes["b"][0]["actions"]
    assert episodes["a"][0]["q_values"] == "nan"  # random has no Q-value


def _episodes_without_times(path: Path) -> list[dict]:
    with open(path / "episodes.csv") as f:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(f)]


@pytest.mark.slow
def test_two_ray_workers_give_the_episodes_one_process_gives(tmp_path: Path, capsys) -> None:
    """--workers 2 runs every episode as a Ray task, two at a time; every episode depends on its set, method and
    cloth only, so the tables and episodes are the one-process run's, in its order."""
    args = (["random"], ["napkin"], 3)
    one = evaluate(*args, interactions=1, out=tmp_path / "one")
    two = evaluate(*args, interactions=1, out=tmp_path / "two", workers=2)
    assert one == two
    rows = _episodes_without_times(tmp_path / "two")
    assert rows == _episodes_without_times(tmp_path / "one")
    assert [r["index"] for r in rows] == ["0", "1", "2"]
    assert (tmp_path / "two" / "results.md").read_text() == (tmp_path / "one" / "results.md").read_text()
    assert main(["--methods", "random", "--workers", "0", "--out", str(tmp_path / "zero")]) == 2
    assert "--workers: 0 is not allowed; expected an integer >= 1" in capsys.readouterr().err


@pytest.mark.parametrize("count", ["-1", "0"])
def test_a_count_below_one_is_refused_in_one_line_and_nothing_is_written(count: str, tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture) -> None:
    """--count -1 and 0 ran no episode and ended in an IndexError traceback from the CSV writer, leaving an empty
    results.csv; they are refused as typed, before anything is written."""
    out = tmp_path / "e"
    assert main(["--methods", "random", "--count", count, "--out", str(out)]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"qdp_evaluate: error: --count: {count} is not allowed; expected an integer in [1, 1000000]"]
    with pytest.raises(ValueError, match=f"--count: {count} is not allowed"):
        evaluate(["random"], ["towel"], count=int(count), interactions=1, out=out)
    assert not out.exists()


def test_every_method_is_checked_before_the_first_episode_runs(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "e"
    assert main(["--methods", "random", f"qdp={tmp_path / 'missing.pt'}", "--sets", "towel", "--count", "1",
                 "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert "[eval]" not in captured.out, "an episode ran before the second method was checked"
    assert captured.err.splitlines() == [f"qdp_evaluate: error: --methods: qdp={tmp_path / 'missing.pt'} is not "
                                         "allowed (it does not exist); expected qdp=CKPT with CKPT an existing file"]
    assert not out.exists()


def test_the_files_appear_together_or_not_at_all(tmp_path: Path) -> None:
    """A failure while the files are written (here episodes.csv refuses an episode read back from a file, after
    results.csv was written) leaves --out as it was and nothing beside it."""
    from qdp_policy.core.episodes import Episode
    from qdp_policy.tools.eval_outputs import summarise, write_outputs

    out = tmp_path / "e"
    out.mkdir()
    (out / "results.csv").write_text("an earlier evaluation's\n")
    run = Episode("random", "towel", 0, np.array([0.3, 0.4]), np.zeros((1, 4)), np.array([np.nan]), np.array([0.2]),
                  grasps=1, wall_s=1.0)
    read_back = Episode("random", "towel", 1, np.array([0.3, 0.5]))  # no grasps or time, which episodes.csv holds
    with pytest.raises(ValueError, match="lacks the grasps"):
        write_outputs(out, [run, read_back], summarise([run]), "# x")
    assert [p.name for p in tmp_path.iterdir()] == ["e"] and [p.name for p in out.iterdir()] == ["results.csv"]
    assert (out / "results.csv").read_text() == "an earlier evaluation's\n"
    with pytest.raises(ValueError, match="no episodes to write"):
        write_outputs(tmp_path / "none", [], [], "# none")
    assert not (tmp_path / "none").exists()


def test_the_committed_evaluation_commands_pass_the_check(monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture) -> None:
    """Every qdp_evaluate command results/rows.yaml records is accepted as it is (QDP_CHECK_ONLY=1: its checkpoints
    load, its sets and --set keys exist; nothing runs)."""
    import os

    import yaml

    root = Path(__file__).resolve().parents[1]
    spec = yaml.safe_load((root / "results" / "rows.yaml").read_text())
    commands = [line.split()[1:] for ev in spec["evaluations"].values() for line in ev["command"].splitlines()
                if line.startswith("qdp_evaluate ")]
    assert len(commands) == len(spec["evaluations"])
    monkeypatch.chdir(root)
    monkeypatch.setenv("QDP_CHECK_ONLY", "1")
    for argv in commands:
        workers = int(argv[argv.index("--workers") + 1]) if "--workers" in argv else 1
        if workers > (os.cpu_count() or 1):
            continue  # refused on this machine, rightly: it has fewer cores than the command asks for
        assert main(argv) == 0, f"{argv}: {capsys.readouterr().err}"
        assert "arguments checked" in capsys.readouterr().out


def test_table_one_cloths_are_evaluation_sets_with_their_own_seeds() -> None:
    assert {"towel", "napkin", "chequered_rag"} <= set(EVAL_SETS)
    seeds = [seed for _, seed in EVAL_SETS.values()]
    assert len(set(seeds)) == len(seeds)


def test_an_unknown_set_names_the_allowed_ones(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"--sets: tablecloth is not allowed \(unknown evaluation set 'tablecloth'\); "
                                         r"expected one of chequered_rag, folded, large, mixed, napkin, normal, "
                                         r"towel, train, train_mixed"):
        evaluate(["random"], ["tablecloth"], count=1, interactions=1, out=tmp_path / "e")
    assert not (tmp_path / "e").exists()


def _tiny_mvp_checkpoint(path: Path) -> Path:
    import dataclasses

    import torch

    from qdp_policy.core.checkpoint import save_checkpoint
    from qdp_policy.core.mvp import MvpConfig, MvpNet
    from qdp_policy.core.train_config import TrainConfig

    cfg = dataclasses.replace(TrainConfig(), method="mvp",
                              mvp=MvpConfig(channels=(4, 8), rotations=2, scales=(1.0,), theta_value=0.2))
    torch.manual_seed(0)
    return save_checkpoint(path, net_state=MvpNet(cfg.mvp).state_dict(), net_config=cfg.net,
                           action=cfg.action.spec(cfg.primitives()), train_config=cfg.to_dict())


def test_mvp_runs_at_its_trained_parameter_or_at_a_value_given_after_a_colon(tmp_path: Path) -> None:
    ckpt = _tiny_mvp_checkpoint(tmp_path / "mvp.pt")
    evaluate([f"mvp={ckpt}", f"mvp={ckpt}:0.1"], ["towel"], count=1, interactions=1, out=tmp_path / "e")
    with open(tmp_path / "e" / "episodes.csv") as f:
        thetas = {row["method"]: row["thetas"] for row in csv.DictReader(f)}
    assert thetas == {"mvp(mvp)": "0.2", "mvp(mvp, 0.1)": "0.1"}
    with pytest.raises(ValueError, match=r"mvp=.*mvp.pt:0.15: .* is not one of lift_height_m's values \[0.1, "):
        evaluate([f"mvp={ckpt}:0.15"], ["towel"], count=1, interactions=1, out=tmp_path / "f")
    with pytest.raises(ValueError, match=r"--methods: mvp=.*:high is not allowed; expected one of .*VALUE a number"):
        evaluate([f"mvp={ckpt}:high"], ["towel"], count=1, interactions=1, out=tmp_path / "g")


def test_a_move_floor_is_named_in_the_label_and_holds_in_the_episode(tmp_path: Path) -> None:
    """`--min-move-m`: every QDP place keeps the floor from its pick (to the pick correction's pixel or two)."""
    import numpy as np

    from qdp_policy.core.inference import write_untrained_checkpoint
    from qdp_policy.core.nets import NetConfig

    ckpt = write_untrained_checkpoint(tmp_path / "qdp.pt", net_config=NetConfig(channels=(4, 8), crop_channels=(4,),
                                                                                theta_hidden=16))
    evaluate([f"qdp={ckpt}"], ["towel"], count=1, interactions=2, out=tmp_path / "m", min_move_m=0.25)
    with open(tmp_path / "m" / "episodes.csv") as f:
        rows = list(csv.DictReader(f))
    assert [row["method"] for row in rows] == ["qdp(qdp, move >= 0.25 m)"]
    moves = [tuple(map(float, a.split(","))) for a in rows[0]["actions"].split()]
    assert len(moves) == 2
    for px, py, qx, qy in moves:
        assert np.hypot(qx - px, qy - py) >= 0.25 - 0.03
    with pytest.raises(ValueError, match=r"--min-move-m: 0.5 is not allowed; expected a number from 0 to 0.3 m"):
        evaluate([f"qdp={ckpt}"], ["towel"], count=1, interactions=1, out=tmp_path / "n", min_move_m=0.5)


def test_a_place_margin_is_named_in_the_label_and_holds_in_the_episode(tmp_path: Path) -> None:
    """`--place-margin-m`: every QDP place keeps the margin inside the workspace's edge (to a pixel or two)."""
    import numpy as np

    from qdp_common.workspace import Workspace
    from qdp_policy.core.inference import write_untrained_checkpoint
    from qdp_policy.core.nets import NetConfig

    ckpt = write_untrained_checkpoint(tmp_path / "qdp.pt", net_config=NetConfig(channels=(4, 8), crop_channels=(4,),
                                                                                theta_hidden=16))
    assert main(["--methods", f"qdp={ckpt}", "--sets", "towel", "--count", "1", "--interactions", "2",
                 "--place-margin-m", "0.08", "--out", str(tmp_path / "e")]) == 0
    with open(tmp_path / "e" / "episodes.csv") as f:
        rows = list(csv.DictReader(f))
    assert [row["method"] for row in rows] == ["qdp(qdp, edge >= 0.08 m)"]
    moves = [tuple(map(float, a.split(","))) for a in rows[0]["actions"].split()]
    assert len(moves) == 2
    q_values = [float(q) for q in rows[0]["q_values"].split()]  # the Q3 of each move, for the stop rule
    assert len(q_values) == 2 and all(np.isfinite(q_values))
    ws = Workspace()
    for _px, _py, qx, qy in moves:
        assert ws.edge_distance_xy(qx, qy) >= 0.08 - 0.015
    assert main(["--methods", f"qdp={ckpt}", "--sets", "towel", "--count", "1", "--interactions", "1",
                 "--place-margin-m", "0.2", "--out", str(tmp_path / "f")]) == 2


def test_the_arm_evaluation_starts_from_the_fast_evaluations_cloth(tmp_path: Path) -> None:
    """--with-arm executes with the Panda under impedance control at 1 kHz from the same start as the fast
    gripper's evaluation (crumpled in the fast physics, laid into the arm's world), so the two pair cloth by
    cloth: the same start coverage and, for the scripted corner rule, the same action."""
    small = ("sim.grid_per_edge=6", "sim.grasp_radius_m=0.08")
    fast = evaluate(["scripted"], ["towel"], count=1, interactions=1, out=tmp_path / "fast", overrides=small)
    arm = evaluate(["scripted"], ["towel"], count=1, interactions=1, out=tmp_path / "arm", overrides=small,
                   with_arm=True)
    episodes = {}
    for run in ("fast", "arm"):
        with open(tmp_path / run / "episodes.csv") as f:
            episodes[run] = list(csv.DictReader(f))[0]
    start = {run: float(e["coverages"].split()[0]) for run, e in episodes.items()}
    after = {run: float(e["coverages"].split()[1]) for run, e in episodes.items()}
    assert start["arm"] == pytest.approx(start["fast"], abs=1e-6)
    assert episodes["arm"]["actions"] == episodes["fast"]["actions"]
    assert episodes["arm"]["grasps"] == "1"  # the arm's gripper closed on the cloth
    assert np.isfinite(after["arm"]) and after["arm"] != after["fast"]  # a different execution, not a copy
    assert "the arm (impedance control" in (tmp_path / "arm" / "results.md").read_text()
    assert "fast gripper" in (tmp_path / "fast" / "results.md").read_text()
    assert arm[0]["episodes"] == fast[0]["episodes"] == 1
    # moves.csv: per interaction what each executor saw; the fast gripper is exactly where it was sent, the
    # arm tracks under impedance control, a little off but within the grasp radius
    moves = {}
    for run in ("fast", "arm"):
        with open(tmp_path / run / "moves.csv") as f:
            rows = list(csv.DictReader(f))
        assert len(rows) == 1 and rows[0]["step"] == "1"
        moves[run] = rows[0]
    assert float(moves["fast"]["grasp_tcp_error_m"]) == 0.0 and float(moves["fast"]["tracking_rms_m"]) == 0.0
    assert 0.0 <= float(moves["arm"]["grasp_tcp_error_m"]) < 0.02
    assert 0.0 < float(moves["arm"]["tracking_rms_m"]) <= float(moves["arm"]["tracking_max_m"])
    assert moves["arm"]["grasp"] == "1" and float(moves["arm"]["grasp_distance_m"]) <= 0.08
    assert float(moves["arm"]["coverage_after"]) == pytest.approx(after["arm"], abs=1e-4)
    assert moves["arm"]["failure"] == moves["arm"]["home_failure"] == moves["arm"]["rejected"] == ""


def test_the_arm_goes_home_after_each_move_out_of_the_next_image() -> None:
    """In arm mode ClothEnv.step ends as primitives_node's goals do, with the arm at its ready posture: left at
    the place it stood over the cloth in the next image, where the policy would pick on it."""

    from qdp_franka_sim.core.config import PhysicsConfig, SimConfig
    from qdp_policy.core.env import ClothEnv
    from qdp_primitives.core.executor import HOME_TCP_M
    from qdp_primitives.core.primitives import PrimitiveConfig, PrimitiveGoal

    from arm_util import arm_sim_config

    fast = SimConfig(physics=PhysicsConfig(grid_per_edge=6, time_step_s=0.0025))
    arm = arm_sim_config(6, fast)
    with ClothEnv(arm, PrimitiveConfig(), 64, 1, crumple_time_step_s=fast.physics.time_step_s) as env:
        env.reset(np.random.default_rng(3))
        v = env.world.vertices()
        pick = v[np.argmax(v[:, 0])].copy()
        pick[2] = 0.0
        place = pick + np.array([-0.1, 0.0, 0.0])
        _obs, _reward, info = env.step(PrimitiveGoal("pick_and_place", pick, place, lift_height_m=0.1, duration_s=10.0))
        assert info.rejected is None and info.failure is None and info.home_failure is None
        assert info.grasp_success and info.grasp_distance_m <= env.sim.gripper.grasp_radius_m
        assert np.isfinite(info.release_error_m) and info.tracking_max_m > 0.0
        assert info.coverage_after == pytest.approx(env.coverage())  # s' is after the move home
        assert np.linalg.norm(env.executor.tcp_position() - np.array(HOME_TCP_M)) < 0.01
