"""qdp_compare: paired differences and move statistics from evaluation files written by qdp_evaluate itself."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from qdp_policy.core.episodes import Episode
from qdp_policy.core.move_stats import moves
from qdp_policy.tools.compare import load_episodes, main, paired, report, stop_rule
from qdp_policy.tools.eval_outputs import summarise, write_outputs


def _episode(method: str, cloth_set: str, index: int, coverages: list[float], thetas: list[float], grasps: int,
             wall_s: float, actions: list[tuple[float, float, float, float]], q_values: list[float] = (),
             moves_: list[dict] = ()) -> Episode:
    """An episode as qdp_evaluate's loop records it."""
    return Episode(method, cloth_set, index, np.array(coverages, float), np.array(actions, float).reshape(-1, 4),
                   np.array(q_values, float), np.array(thetas, float), grasps=grasps, wall_s=wall_s,
                   moves=tuple(moves_))


def _write(out: Path, method: str, improvements: list[float], place_offset_m: float = 0.05,
           with_actions: bool = True) -> Path:
    """An evaluation of len(improvements) cloths: start 0.3, the whole gain in the first of 2 interactions."""
    results = []
    for i, gain in enumerate(improvements):
        actions = [(0.5, 0.0, 0.5 + place_offset_m, 0.0), (0.5, 0.1, 0.5, 0.1 + 0.3)] if with_actions else []
        results.append(_episode(method, "normal", i, [0.3, 0.3 + gain, 0.3 + gain], [0.2, 0.2], 2, 1.0,
                                     actions))
    write_outputs(out, results, summarise(results), f"# {method}")
    if not with_actions:  # as an evaluation from before the actions column wrote it
        path = out / "episodes.csv"
        lines = path.read_text().splitlines()
        path.write_text("\n".join(line.rsplit(",", 2)[0] for line in lines) + "\n")  # actions and q_values
    return out


def test_paired_difference_is_per_cloth(tmp_path: Path) -> None:
    base = load_episodes(str(_write(tmp_path / "a", "qdp(x)", [0.10, 0.20, 0.30])))[1]
    other = load_episodes(str(_write(tmp_path / "b", "random", [0.05, 0.25, 0.10])))[1]
    p = paired(base, other)
    diff = np.array([0.05, -0.05, 0.20])
    assert p["cloths"] == 3 and p["base_better"] == 2
    assert p["diff_mean"] == pytest.approx(diff.mean(), abs=1e-4)
    assert p["diff_se"] == pytest.approx(diff.std(ddof=1) / np.sqrt(3), abs=1e-4)
    # only the shared cloths are paired
    fewer = load_episodes(str(_write(tmp_path / "c", "random", [0.0, 0.0])))[1]
    assert paired(base, fewer)["cloths"] == 2


def test_split_runs_join_and_a_file_with_several_methods_needs_a_prefix(tmp_path: Path) -> None:
    first = _write(tmp_path / "a", "qdp(x)", [0.1, 0.2])
    second = tmp_path / "b"
    results = [_episode("qdp(x)", "normal", 2, [0.3, 0.4], [0.2], 1, 1.0, [(0.5, 0.0, 0.6, 0.0)]),
               _episode("random", "normal", 2, [0.3, 0.3], [0.2], 1, 1.0, [(0.5, 0.0, 0.6, 0.0)])]
    write_outputs(second, results, summarise(results), "# two")
    with pytest.raises(ValueError, match=r"holds \['qdp\(x\)', 'random'\]: add @PREFIX"):
        load_episodes(f"{first}+{second}")
    label, joined = load_episodes(f"{first}+{second}@qdp")
    assert sorted(e.index for e in joined) == [0, 1, 2] and label.startswith("qdp(x)")
    with pytest.raises(ValueError, match="evaluates a cloth twice"):
        load_episodes(f"{first}+{first}")


def test_moves_counts_short_places_and_their_gains(tmp_path: Path) -> None:
    eps = load_episodes(str(_write(tmp_path / "a", "qdp(x)", [0.10, 0.20], place_offset_m=0.05)))[1]
    m = moves(eps)
    assert m["interactions"] == 4 and m["short"] == 2  # the 5 cm places; the 30 cm ones are long
    assert m["short_gain_pp"] == pytest.approx(15.0, abs=0.01) and m["long_gain_pp"] == pytest.approx(0.0, abs=0.01)
    assert m["median_m"] == pytest.approx(0.175, abs=1e-3)
    assert m["distinct_places"] == 2
    assert moves(eps, short_m=0.01)["short"] == 0
    assert "| 0 of 4 | 17.5 cm | - | +7.50 pp (4) | 2 |" in report([str(tmp_path / "a")], with_moves=True, short_m=0.01)


def test_moves_counts_places_on_the_workspace_edge_and_the_busiest_place(tmp_path: Path) -> None:
    from qdp_common.workspace import Workspace

    # each cloth: a place at (0.55, 0.0), 17 cm inside, then one at (0.5, 0.4), outside |y| <= 0.35
    eps = load_episodes(str(_write(tmp_path / "a", "qdp(x)", [0.10, 0.20], place_offset_m=0.05)))[1]
    m = moves(eps, workspace=Workspace())
    assert m["edge"] == 2 and m["edge_gain_pp"] == pytest.approx(0.0, abs=0.01)
    assert m["busiest_place_m"] == (0.5, 0.4) and m["busiest_count"] == 2  # a tie: the smaller x
    assert moves(eps, workspace=Workspace(y_abs_max_m=0.6), edge_m=0.02)["edge"] == 0
    assert moves(eps, workspace=Workspace(), edge_m=0.3)["edge"] == 4
    text = report([str(tmp_path / "a")], with_moves=True, workspace=Workspace())
    assert "| 2 of 4 (+0.00 pp) | (0.50, 0.40) m, 2 |" in text


def test_report_and_cli_errors(tmp_path: Path, capsys) -> None:
    a = _write(tmp_path / "a", "qdp(x)", [0.10, 0.20])
    old = _write(tmp_path / "old", "random", [0.05, 0.05], with_actions=False)
    text = report([str(a), str(old)], with_moves=True)
    assert "| random (old) | 2 | +0.050 ± 0.000 | +10.0 ± 5.0 pp | 2 of 2 |" in text
    assert "| random (old) | not recorded" in text
    assert main([str(a)]) == 2
    assert "expected a base and at least one evaluation to compare with it" in capsys.readouterr().err
    assert main([str(tmp_path / "missing"), str(a)]) == 2
    assert "missing does not exist: give an evaluation" in capsys.readouterr().err
    assert main([str(a), f"{a}@mvp"]) == 2
    assert "no method starting with 'mvp'" in capsys.readouterr().err
    (tmp_path / "bad.csv").write_text("method,set,index,coverages\nqdp(x),normal,0,0.3 oops\n")
    assert main([str(a), str(tmp_path / "bad.csv")]) == 2
    assert "bad.csv line 2" in capsys.readouterr().err
    (tmp_path / "nan.csv").write_text("method,set,index,coverages\nqdp(x),normal,0,0.3 nan\n")
    assert main([str(a), str(tmp_path / "nan.csv")]) == 2
    assert "nan.csv line 2: the coverages must be one or more finite numbers" in capsys.readouterr().err
    assert main([str(a), str(a / "episodes.csv")]) == 0
    assert "| qdp(x) (a) | 2 |" in capsys.readouterr().out
    assert main([str(a), "--moves", "--short-m", "-1"]) == 2
    assert main([str(a), str(a), "--moves"]) == 0
    out = capsys.readouterr().out
    assert "places under 10 cm" in out and "within 2 cm of the workspace edge" in out
    assert main([str(a), "--moves", "--edge-m", "0"]) == 2
    assert "--edge-m: 0 is not allowed; expected a number in (0, 0.5) m" in capsys.readouterr().err
    (tmp_path / "sim.yaml").write_text("sim_node:\n  ros__parameters:\n    workspace:\n      y_abs_max_m: oops\n")
    assert main([str(a), "--moves", "--sim-config", str(tmp_path / "sim.yaml")]) == 2
    assert "y_abs_max_m" in capsys.readouterr().err


@pytest.mark.parametrize(("text", "error"), [
    ("method,set,index,coverages\nqdp(x),normal,0\n", "line 2: fewer fields than the header's"),
    ("method,set,index,coverages\nqdp(x),normal,0,0.3,0.4\n", "line 2: more fields than the header's"),
    ("method,set,index,coverages\nqdp(x),normal,0,0.3\x00\n", "line 2: could not convert string to float"),
    ("method,set,index,coverages\n\xff\xfe,normal,0,0.3\n", "cannot be read as a CSV file"),
    ("method,set,index,coverages\n", "holds no episodes"),
])
def test_a_malformed_episodes_csv_is_refused_naming_the_file(tmp_path: Path, text: str, error: str,
                                                             capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "episodes.csv"
    path.write_bytes(text.encode("latin-1"))
    with pytest.raises(ValueError, match=error):
        load_episodes(str(path))
    good = _write(tmp_path / "good", "qdp(x)", [0.1])
    assert main([str(good), str(path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and error in err[0]
    assert err[0].startswith(f"qdp_compare: error: EVALUATION: {path} is not allowed")


def test_probe_tells_a_place_net_that_ignores_the_pick_from_one_that_uses_it() -> None:
    """On a uniform image every crop looks the same: the paper's place-net gives one map whatever the pick (a
    location prior), the offset place-net a different map per pick."""
    import dataclasses

    import torch

    from qdp_policy.core.nets import NetConfig, QdpNet
    from qdp_policy.tools.probe import probe_place

    torch.manual_seed(0)
    cfg = NetConfig(image_side_px=64, channels=(4, 8), stem_stride=2, crop_px=8, crop_channels=(4,), theta_hidden=16,
                    num_theta=3)
    gray = np.full((64, 64), 0.5, np.float32)
    cloth = np.zeros((64, 64), bool)
    cloth[20:44, 20:44] = True  # crops of 8 px around these picks stay inside the uniform image
    ws = np.ones((64, 64), bool)
    plain = probe_place(QdpNet(cfg), gray, cloth, ws, 12, np.random.default_rng(0))
    assert plain.picks == 12 and plain.distinct_places == 1 and plain.std_over_picks == pytest.approx(0, abs=1e-7)
    offset = probe_place(QdpNet(dataclasses.replace(cfg, place_pick_offset=True)), gray, cloth, ws, 12,
                         np.random.default_rng(0))
    assert offset.std_over_picks > 1e-4
    with pytest.raises(ValueError, match="cloth mask is empty"):
        probe_place(QdpNet(cfg), gray, np.zeros_like(cloth), ws, 4, np.random.default_rng(0))


def test_the_stop_rule_cuts_each_episode_before_its_first_low_q_move(tmp_path: Path) -> None:
    act = (0.5, 0.0, 0.6, 0.0)
    results = [_episode("qdp(x)", "normal", 0, [0.3, 0.5, 0.8, 0.4], [0.1] * 3, 3, 1.0, [act] * 3,
                             [1.0, 0.6, -0.2]),
               _episode("qdp(x)", "normal", 1, [0.2, 0.6, 0.7, 0.9], [0.1] * 3, 3, 1.0, [act] * 3,
                             [2.0, 0.1, 0.5])]
    write_outputs(tmp_path / "e", results, summarise(results), "# q")
    eps = load_episodes(str(tmp_path / "e"))[1]
    assert eps[0].q_values.tolist() == [1.0, 0.6, -0.2]
    never = stop_rule(eps, -1.0)  # no move is below: the episodes as run
    assert never["stopped"] == 0 and never["final_mean"] == pytest.approx(0.65) and never["final_diff_mean"] == 0
    at_zero = stop_rule(eps, 0.0)  # cloth 0 stops before its third move (0.8 kept, not 0.4); cloth 1 runs on
    assert at_zero["stopped"] == 1 and at_zero["moves_mean"] == pytest.approx(2.5)
    assert at_zero["final_mean"] == pytest.approx((0.8 + 0.9) / 2) and (at_zero["better"], at_zero["worse"]) == (1, 0)
    strict = stop_rule(eps, 0.7)  # cloth 0 stops after one move (0.5), cloth 1 after one (0.6, not 0.9)
    assert strict["final_mean"] == pytest.approx(0.55) and strict["max_mean"] == pytest.approx(0.55)
    assert (strict["better"], strict["worse"]) == (1, 1)
    text = report([str(tmp_path / "e")], stop_q=[0.0, 0.7])
    assert "| 0 | 1 of 2 | 2.5 |" in text and "| 0.7 | 2 of 2 | 1.0 |" in text


def test_the_stop_rule_needs_the_q_values(tmp_path: Path) -> None:
    eps = load_episodes(str(_write(tmp_path / "a", "random", [0.1])))[1]
    with pytest.raises(ValueError, match="has no Q-values of its moves"):
        stop_rule(eps, 0.0)


def _with_moves(out: Path, method: str, first_gain: float, first_place_x: float, grasp_cm: float,
                failure: str | None = None) -> Path:
    """Two cloths, two interactions each, with moves.csv rows made by move_record from StepInfos."""
    from qdp_policy.core.env import StepInfo
    from qdp_policy.core.episodes import move_record
    from qdp_primitives.core.primitives import PrimitiveGoal

    results = []
    for i in range(2):
        goal = PrimitiveGoal("pick_and_place", np.array([0.5, 0.0, 0.01]), np.array([first_place_x, 0.0, 0.0]),
                             lift_height_m=0.1, duration_s=10.0)
        moves_ = [move_record(k + 1, 0.1, goal, StepInfo(0.3, 0.3 + first_gain, True, grasp_distance_m=grasp_cm / 100,
                                                         grasp_tcp_error_m=0.002, release_error_m=0.03,
                                                         tracking_rms_m=0.004, tracking_max_m=0.01 * (k + 1),
                                                         failure=failure if k == 1 else None))
                  for k in range(2)]
        results.append(_episode(method, "normal", i, [0.3, 0.3 + first_gain, 0.3 + first_gain], [0.1, 0.1], 2,
                                     1.0, [(0.5, 0.0, first_place_x, 0.0), (0.5, 0.1, 0.5, 0.4)], [1.0, 1.0], moves_))
    write_outputs(out, results, summarise(results), f"# {method}")
    return out


def test_executor_describes_the_moves_and_pairs_the_first_moves_that_are_the_same(tmp_path: Path) -> None:
    from qdp_policy.core.move_stats import executor_summary, first_moves
    from qdp_policy.tools.compare import load_moves

    fast = _with_moves(tmp_path / "fast", "qdp(p)", 0.20, 0.6, 0.5)
    arm = _with_moves(tmp_path / "arm", "qdp(p)", 0.15, 0.6, 1.5, failure="lift: tracking error 0.06 m")
    other = _with_moves(tmp_path / "other", "qdp(p)", 0.10, 0.7, 1.5)  # a different first move
    x = executor_summary(load_moves(str(arm)))
    assert x["moves"] == 4 and x["grasps"] == 4 and x["aborted"] == 2 and x["home_failed"] == x["rejected"] == 0
    assert x["grasp_median_m"] == pytest.approx(0.015) and x["tracking_max_m"] == pytest.approx(0.02)
    base = load_episodes(str(fast))[1]
    same = first_moves(base, load_episodes(str(arm))[1])
    assert same["same"] == same["cloths"] == 2 and same["diff_mean"] == pytest.approx(0.05)
    assert first_moves(base, load_episodes(str(other))[1])["same"] == 0
    text = report([str(fast), str(arm), str(other)], with_executor=True)
    assert "| 4 of 4 | 1.5 cm / 1.5 cm |" in text and "| 2 of 2 | +5.0 ± 0.0 pp | 2 of 2 |" in text
    assert "| 0 of 2 | - |" in text
    (tmp_path / "fast" / "moves.csv").unlink()  # an evaluation from before moves.csv
    with pytest.raises(ValueError, match="re-run it for --executor"):
        report([str(fast), str(arm)], with_executor=True)


def _write_sets(out: Path, method: str, normal: list[float], large: list[float]) -> Path:
    """An evaluation of normal cloths 0.. and large cloths 0.. with the given improvements (start 0.3)."""
    results = [_episode(method, name, i, [0.3, 0.3 + gain], [0.2], 1, 1.0, [(0.5, 0.0, 0.6, 0.0)])
               for name, gains in (("normal", normal), ("large", large)) for i, gain in enumerate(gains)]
    write_outputs(out, results, summarise(results), f"# {method}")
    return out


def test_pool_averages_each_methods_runs_per_cloth_then_pairs_them(tmp_path: Path) -> None:
    from qdp_policy.core.stats import pooled

    a0 = load_episodes(str(_write_sets(tmp_path / "a0", "qdp(s0)", [0.1, 0.2, 0.3], [0.4])))[1]
    a1 = load_episodes(str(_write_sets(tmp_path / "a1", "qdp(s1)", [0.3, 0.2, 0.1, 0.5], [0.2])))[1]
    b0 = load_episodes(str(_write_sets(tmp_path / "b0", "mvp(s0)", [0.0, 0.1, 0.1], [0.1])))[1]
    b1 = load_episodes(str(_write_sets(tmp_path / "b1", "mvp(s1)", [0.2, 0.1, 0.3], [0.3])))[1]
    rows = {r["set"]: r for r in pooled([a0, a1], [b0])}
    # per cloth A's mean is 0.2, 0.2, 0.2 (normal) and 0.3 (large); normal cloth 3 is a1's only, so left out
    normal = np.array([0.2, 0.1, 0.1])
    assert rows["normal"]["cloths"] == 3 and rows["normal"]["a_better"] == 3
    assert rows["normal"]["diff_mean"] == pytest.approx(normal.mean(), abs=1e-4)
    assert rows["normal"]["diff_se"] == pytest.approx(normal.std(ddof=1) / np.sqrt(3), abs=1e-4)
    assert rows["normal"]["diff_median"] == pytest.approx(0.1, abs=1e-4)
    assert rows["large"]["cloths"] == 1 and rows["large"]["diff_mean"] == pytest.approx(0.2, abs=1e-4)
    assert np.isnan(rows["large"]["diff_se"])
    assert rows["all"]["cloths"] == 4 and rows["all"]["diff_mean"] == pytest.approx(0.15, abs=1e-4)
    # equal numbers of runs: the mean of the seed-by-seed paired differences
    both = {r["set"]: r for r in pooled([a0, a1], [b0, b1])}["all"]["diff_mean"]
    assert both == pytest.approx((paired(a0, b0)["diff_mean"] + paired(a1, b1)["diff_mean"]) / 2, abs=1e-4)
    # one run of each: the plain paired difference
    assert pooled([a0], [b0])[2]["diff_mean"] == pytest.approx(paired(a0, b0)["diff_mean"], abs=1e-4)


def test_pool_cli_prints_the_table_and_names_what_is_wrong(tmp_path: Path, capsys) -> None:
    a0, a1 = _write_sets(tmp_path / "a0", "qdp(s0)", [0.1, 0.2, 0.3], [0.4]), _write_sets(tmp_path / "a1", "qdp(s1)",
                                                                                        [0.3, 0.2, 0.1], [0.2])
    b0 = _write_sets(tmp_path / "b0", "mvp(s0)", [0.0, 0.1, 0.1], [0.1])
    assert main(["--pool", str(a0), str(a1), "vs", str(b0)]) == 0
    out = capsys.readouterr().out
    assert "A = the mean of 2 run(s) (qdp(s0) (a0); qdp(s1) (a1)), B = the mean of 1 run(s) (mvp(s0) (b0))" in out
    assert "| normal | 3 | +0.200 | +0.067 | +13.3 ± 3.3 pp | 3 of 3 | +10.0 pp |" in out
    assert "| large | 1 | +0.300 | +0.100 | +20.0 ± - pp | 1 of 1 | +20.0 pp |" in out
    assert "| all | 4 |" in out
    assert main(["--pool", str(a0), str(b0)]) == 2
    assert "A1 [A2 ...] vs B1 [B2 ...] (one 'vs')" in capsys.readouterr().err
    assert main(["--pool", "vs", str(b0)]) == 2
    assert "at least one run on each side of 'vs'" in capsys.readouterr().err
    assert main(["--pool", str(a0), "vs", str(b0), "--moves"]) == 2
    assert "--moves: 'with --pool' is not allowed; expected --pool without --moves" in capsys.readouterr().err
    far = tmp_path / "far"
    results = [_episode("mvp(s2)", "normal", 7, [0.3, 0.4], [0.2], 1, 1.0, [(0.5, 0.0, 0.6, 0.0)])]
    write_outputs(far, results, summarise(results), "# far")
    assert main(["--pool", str(a0), "vs", str(far)]) == 2
    assert "no cloth (set and index) was evaluated by every pooled run" in capsys.readouterr().err
    assert main(["--pool", str(a0), "vs", str(tmp_path / "missing")]) == 2
    assert "missing does not exist" in capsys.readouterr().err


def test_the_evaluation_table_gives_mean_and_standard_error(tmp_path: Path) -> None:
    """results.md's ± is the standard error over the cloths (ddof 1), as in qdp_compare and qdp_report; results.csv
    keeps the standard deviation beside it."""
    out = _write(tmp_path / "a", "qdp(x)", [0.10, 0.20, 0.30])
    se, std = np.std([0.1, 0.2, 0.3], ddof=1) / np.sqrt(3), np.std([0.1, 0.2, 0.3])
    text = (out / "results.md").read_text()
    assert "| max coverage ± SE | improvement ± SE |" in text
    assert f"| +0.200 ± {se:.3f} |" in text and f"{std:.3f}" not in text
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert {"improvement_std", "improvement_se", "max_coverage_std", "max_coverage_se"} <= set(header)
