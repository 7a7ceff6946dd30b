"""The stop rule (qdp_policy.core.stop): the budget, the target coverage, the greedy move's Q3 against a threshold;
its offline form on recorded episodes equals a live evaluation with it; the threshold is chosen on training
cloths only; policy_node's configured threshold is the one chosen for the shipped policy."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from qdp_policy.core.stop import (
    MAX_INTERACTIONS,
    NO_GAIN_EXPECTED,
    TARGET_COVERAGE,
    StopRule,
    choose_threshold,
    truncate,
    value_stop_problem,
)

ROOT = Path(__file__).resolve().parents[1]


def test_the_rule_ends_at_the_budget_the_target_and_a_low_value() -> None:
    rule = StopRule(3, 0.9, 0.2)
    assert rule.before_deciding(0, 0.95) is None  # the start's coverage is the crumpling's: the target counts later
    assert rule.before_deciding(1, 0.95) == TARGET_COVERAGE
    assert rule.before_deciding(2, 0.5) is None
    assert rule.before_deciding(3, 0.5) == MAX_INTERACTIONS
    assert rule.before_moving(0.19) == NO_GAIN_EXPECTED
    assert rule.before_moving(0.2) is None
    assert rule.before_moving(math.nan) is None  # a method without a Q3 stops only at the target or the budget
    assert StopRule(3).before_moving(-50.0) is None  # no threshold: the value rule is off
    assert "Q3 0.100 < 0.2" in rule.describe(NO_GAIN_EXPECTED, 0.1)
    assert "target 0.9" in rule.describe(TARGET_COVERAGE, coverage=0.93)


@pytest.mark.parametrize("kwargs, message", [({"max_interactions": 0}, "max_interactions must be 1 or more"),
                                             ({"target_coverage": 1.5}, r"target_coverage must be in \[0, 1.01\]"),
                                             ({"q_threshold": math.inf}, "q_threshold must be a finite number")])
def test_a_bad_rule_is_refused_by_name(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        StopRule(**kwargs)


def test_truncation_stops_before_the_first_low_value_or_after_the_target() -> None:
    coverages = [0.3, 0.5, 0.7, 0.6, 0.65]
    q = [1.0, 0.8, -0.1, 0.5]
    cut = truncate(coverages, q, StopRule(10, None, 0.0))
    assert (cut.moves, cut.reason, cut.coverages.tolist()) == (2, NO_GAIN_EXPECTED, [0.3, 0.5, 0.7])
    cut = truncate(coverages, q, StopRule(10, 0.7, None))
    assert (cut.moves, cut.reason) == (2, TARGET_COVERAGE)
    cut = truncate(coverages, q, StopRule(10, None, -5.0))
    assert (cut.moves, cut.reason) == (4, MAX_INTERACTIONS)
    assert truncate(coverages, q, StopRule(10, None, 2.0)).moves == 0
    assert truncate(coverages, q, StopRule(1)).moves == 1


def test_the_threshold_maximises_the_final_coverage_in_the_middle_of_the_best_range() -> None:
    # episode 1 loses coverage on its last move (Q3 0.1); episode 2 gains on a move of Q3 0.3
    episodes = [([0.2, 0.6, 0.9, 0.5], [1.2, 0.9, 0.1]), ([0.3, 0.5, 0.8], [0.7, 0.3])]
    choice = choose_threshold(episodes, max_interactions=10)
    assert 0.1 < choice.threshold < 0.3
    assert choice.final_mean == pytest.approx((0.9 + 0.8) / 2)
    assert choice.moves_mean == pytest.approx((2 + 2) / 2)
    never = choice.table[0]
    assert never[1] == pytest.approx((0.5 + 0.8) / 2) and never[3] == pytest.approx(2.5)  # every move made
    with pytest.raises(ValueError, match="needs episodes"):
        choose_threshold([])
    with pytest.raises(ValueError, match="no Q3"):
        choose_threshold([([0.2, 0.3], [math.nan])])


def test_the_value_rule_needs_a_qdp_policy_on_the_coverage_change_reward() -> None:
    assert value_stop_problem({"sdqn": {"reward": "coverage_change"}}, "a.pt") is None
    assert "the value stop rule does not apply" in value_stop_problem({"sdqn": {"reward": "coverage"}}, "a.pt")
    assert "not a QDP policy" in value_stop_problem({"method": "mvp", "sdqn": {"reward": "coverage_change"}}, "m.pt")


def _valued_checkpoint(path: Path) -> Path:
    """A small untrained network recorded as trained on the coverage-change reward."""
    from qdp_policy.core.checkpoint import load_checkpoint, save_checkpoint
    from qdp_policy.core.inference import write_untrained_checkpoint
    from qdp_policy.core.nets import NetConfig

    raw = write_untrained_checkpoint(path.with_name("raw.pt"), seed=3,
                                     net_config=NetConfig(channels=(4, 8), crop_channels=(4,), theta_hidden=16))
    payload = load_checkpoint(raw)
    return save_checkpoint(path, net_state=payload["net"], net_config=payload["net_config"], action=payload["action"],
                           train_config={"sdqn": {"reward": "coverage_change"}})


def _rows(folder: Path) -> list[dict]:
    with open(folder / "episodes.csv") as f:
        return list(csv.DictReader(f))


COARSE = ("sim.grid_per_edge=8", "sim.time_step_s=0.004", "sim.grasp_radius_m=0.07")


def test_a_live_evaluation_with_the_rule_is_the_full_run_cut_where_the_rule_says(tmp_path: Path) -> None:
    from qdp_policy.tools.evaluate import evaluate

    ckpt = _valued_checkpoint(tmp_path / "valued.pt")
    evaluate([f"qdp={ckpt}"], ["towel"], count=1, interactions=4, out=tmp_path / "full", overrides=COARSE)
    full = _rows(tmp_path / "full")[0]
    coverages = [float(x) for x in full["coverages"].split()]
    q = [float(x) for x in full["q_values"].split()]
    assert full["stop"] == MAX_INTERACTIONS and len(q) == 4 and all(np.isfinite(q))
    # a threshold that lets one or more moves through and then fires, where the values allow it
    fires_later = [q[i] + 1e-3 for i in range(1, len(q)) if min(q[:i]) >= q[i] + 1e-3]
    threshold = round(fires_later[0] if fires_later else float(np.min(q)) + 1e-3, 4)
    target = max(coverages[1:]) - 1e-3  # the CSV's coverages are rounded to 4 decimals
    for kwargs, rule in (({"stop_q": threshold}, StopRule(4, None, threshold)),
                         ({"target_coverage": target}, StopRule(4, target, None))):
        name = "live_" + next(iter(kwargs))
        evaluate([f"qdp={ckpt}"], ["towel"], count=1, interactions=4, out=tmp_path / name, overrides=COARSE,
                 **kwargs)
        live = _rows(tmp_path / name)[0]
        cut = truncate(coverages, q, rule)
        assert live["stop"] == cut.reason
        assert [float(x) for x in live["coverages"].split()] == pytest.approx(cut.coverages.tolist(), abs=1e-4)
        assert live["actions"].split() == full["actions"].split()[:cut.moves]
    assert "stop Q3 <" in _rows(tmp_path / "live_stop_q")[0]["method"]
    assert "target" in _rows(tmp_path / "live_target_coverage")[0]["method"]


def test_the_evaluator_refuses_the_value_rule_where_it_does_not_apply(tmp_path: Path) -> None:
    from qdp_policy.core.inference import write_untrained_checkpoint
    from qdp_policy.tools.evaluate import evaluate

    untrained = write_untrained_checkpoint(tmp_path / "u.pt")
    with pytest.raises(ValueError, match="the value stop rule does not apply"):
        evaluate([f"qdp={untrained}"], ["towel"], count=1, interactions=1, out=tmp_path / "a", stop_q=0.0)
    with pytest.raises(ValueError, match="--stop-q applies to qdp=CKPT"):
        evaluate(["random"], ["towel"], count=1, interactions=1, out=tmp_path / "b", stop_q=0.0)
    with pytest.raises(ValueError, match="target_coverage must be in"):
        evaluate(["random"], ["towel"], count=1, interactions=1, out=tmp_path / "c", target_coverage=2.0)
    assert not (tmp_path / "a").exists() and not (tmp_path / "c").exists()


def _write_episodes(path: Path, cloth_set: str) -> Path:
    path.mkdir(parents=True)
    with (path / "episodes.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["method", "set", "index", "coverages", "q_values", "stop"])
        w.writerow(["qdp(x)", cloth_set, 0, "0.2 0.6 0.9 0.5", "1.2 0.9 0.1", "max_interactions"])
        w.writerow(["qdp(x)", cloth_set, 1, "0.3 0.5 0.8 0.8", "0.7 0.3 0.05", "max_interactions"])
    return path


def test_qdp_compare_chooses_the_threshold_on_training_cloths_only(tmp_path: Path, capsys) -> None:
    from qdp_policy.tools.compare import main

    assert main([str(_write_episodes(tmp_path / "train", "train")), "--choose-stop-q"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[-1].startswith("RESULT stop_q_threshold=")
    assert main([str(_write_episodes(tmp_path / "eval", "normal")), "--choose-stop-q"]) == 2
    assert "chosen on training cloths only" in capsys.readouterr().err


def test_policy_node_uses_the_threshold_chosen_for_the_shipped_policy_on_training_cloths() -> None:
    """config/policy.yaml's stop_q_threshold stops the same moves of the committed training-cloth episodes
    (results/stop_tuning, the shipped policy with every move made) as `qdp_compare --choose-stop-q` chooses."""
    from qdp_policy.core.episodes import read_episodes

    params = yaml.safe_load((ROOT / "config" / "policy.yaml").read_text())["policy_node"]["ros__parameters"]
    assert Path(params["checkpoint"]) == Path("models/qdp_policy.pt") and params["stop_on_value"] is True
    episodes = read_episodes(ROOT / "results" / "stop_tuning")
    assert episodes and {e.cloth_set for e in episodes} == {"train"}
    assert {e.method for e in episodes} == {"qdp(qdp_policy)"}
    target = params["target_coverage"]
    choice = choose_threshold([(e.coverages, e.q_values) for e in episodes], params["max_interactions"], target)
    for e in episodes:
        chosen = truncate(e.coverages, e.q_values, StopRule(params["max_interactions"], target, choice.threshold))
        configured = truncate(e.coverages, e.q_values,
                              StopRule(params["max_interactions"], target, params["stop_q_threshold"]))
        assert configured.moves == chosen.moves, f"cloth {e.index}"


def test_the_deployed_stop_row_is_what_a_live_run_with_the_rule_gives() -> None:
    """docs/results.md's deployment row with the stop rule cuts the every-move episodes where the rule ends them;
    the rule run live on the arm (results/deploy_stop_check) gives the same episodes."""
    from qdp_policy.core.episodes import read_episodes
    from qdp_policy.tools.results import load_all

    spec = yaml.safe_load((ROOT / "results" / "rows.yaml").read_text())
    derived = {e.index: e for e in load_all(ROOT / "results", spec)["deploy_shipped_stop"]}
    live = read_episodes(ROOT / "results" / "deploy_stop_check")
    assert live and any(e.stop != MAX_INTERACTIONS for e in live)  # the rule ended these early
    for e in live:
        d = derived[e.index]
        assert (d.method, d.stop) == (e.method, e.stop), f"cloth {e.index}"
        assert d.coverages.tolist() == pytest.approx(e.coverages.tolist(), abs=1e-4), f"cloth {e.index}"
        assert np.allclose(d.actions, e.actions, atol=1e-4) and np.allclose(d.q_values, e.q_values, atol=1e-4)
