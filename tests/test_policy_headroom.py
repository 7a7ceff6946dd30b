"""qdp_policy.core.headroom: the cross-validated oracle headroom on synthetic gain matrices with known answers, the
bootstrap's coverage, and the headroom tables rendered from a per-run CSV (no physics)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from qdp_policy.core.headroom import choice, headroom
from qdp_policy.tools.headroom_report import RUN_COLUMNS, matrices, render_headroom, summarise


def noisy_pair(truth: np.ndarray, rng: np.random.Generator, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Two independent noisy runs of the (S, V) true gains."""
    return truth + rng.normal(0.0, sigma, truth.shape), truth + rng.normal(0.0, sigma, truth.shape)


def test_no_state_dependence_gives_no_headroom_though_the_in_sample_oracle_would() -> None:
    rng = np.random.default_rng(0)
    states, level = 200, rng.normal(0.0, 10.0, (200, 1))  # cloths differ by far more than the values do
    truth = level + np.array([0.0, 1.0, 2.0, 1.0, 0.0])  # the same best value (index 2) for every state
    first, replicate = noisy_pair(truth, rng, 2.0)
    res = headroom(first, replicate, np.arange(states), np.random.default_rng(1))
    assert res.best_fixed_index == 2
    assert -1.5 < res.headroom <= 0.2  # choosing per state only picks up the first runs' noise
    assert res.low < 0.0 < res.high or res.high <= 0.0
    in_sample = headroom(first, first, np.arange(states), np.random.default_rng(1))
    assert in_sample.headroom > 1.0, "scored on the runs it was chosen on, the oracle gains from the noise alone"
    assert res.replicate_abs_diff == pytest.approx(2.0 * 2.0 / np.sqrt(np.pi), rel=0.1)  # E|N(0, 2 sigma^2)|


def test_a_best_value_that_moves_with_the_state_gives_the_known_headroom() -> None:
    # 6 states best at value 0, 4 at value 1, by 10 pp; no noise: the oracle gains 10 everywhere, the best fixed
    # value (0) gains 10 on 6 of 10 states, so H = 10 - 6 = 4
    first = np.array([[10.0, 0.0, 0.0]] * 6 + [[0.0, 10.0, 0.0]] * 4)
    res = headroom(first, first.copy(), [f"c{i}" for i in range(10)], np.random.default_rng(2))
    assert (res.headroom, res.oracle, res.fixed) == pytest.approx((4.0, 10.0, 6.0))
    assert res.best_fixed_index == 0 and res.best_counts == (6, 4, 0)
    assert res.first_means == pytest.approx((6.0, 4.0, 0.0)) and res.replicate_abs_diff == 0.0
    assert res.low <= 4.0 <= res.high and res.low >= 0.0
    assert (res.states, res.cloths) == (10, 10)


def test_a_chooser_is_scored_against_the_best_fixed_value_with_the_known_answer() -> None:
    # the states of the test above: 6 best at value 0, 4 at value 1; the best fixed value (0) gains 6 on average
    first = np.array([[10.0, 0.0, 0.0]] * 6 + [[0.0, 10.0, 0.0]] * 4)
    cloths = [f"c{i}" for i in range(10)]
    oracle = choice(first, first.copy(), cloths, first.copy(), np.random.default_rng(2))
    assert oracle.captured == pytest.approx(4.0) == pytest.approx(oracle.headroom)  # the oracle captures H
    assert oracle.chosen_counts == (6, 4, 0) and oracle.rank_correlation > 0.8
    constant = choice(first, first.copy(), cloths, np.tile([0.0, 1.0, 0.0], (10, 1)), np.random.default_rng(2))
    assert constant.captured == pytest.approx(4.0 - 6.0)  # always value 1: 4 states gain 10, the fixed value 6
    assert constant.chosen_counts == (0, 10, 0)
    wrong = choice(first, first.copy(), cloths, -first, np.random.default_rng(2))
    assert wrong.captured == pytest.approx(-6.0) and wrong.rank_correlation < -0.8  # never a state's best
    half = first.copy()
    half[:3] = [0.0, 0.0, 1.0]  # 3 of the 6 value-0 states mis-chosen: 3 x 10 pp lost of the oracle's 100
    assert choice(first, first.copy(), cloths, half, np.random.default_rng(2)).captured == pytest.approx(1.0)
    assert wrong.low <= wrong.captured <= wrong.high
    with pytest.raises(ValueError, match="scores"):
        choice(first, first, cloths, first[:, :2], np.random.default_rng(0))


def test_states_of_one_cloth_are_resampled_together() -> None:
    first = np.array([[10.0, 0.0]] * 6 + [[0.0, 10.0]] * 4)
    res = headroom(first, first, ["a", "a", "b", "b", "c", "c", "d", "d", "e", "e"], np.random.default_rng(3))
    assert (res.states, res.cloths) == (10, 5)
    assert res.headroom == pytest.approx(4.0)


@pytest.mark.parametrize("states_per_cloth", [1, 2])
def test_the_bootstrap_interval_covers_the_true_headroom_about_95_percent_of_the_time(states_per_cloth: int) -> None:
    """Cloths best at value 0 with probability 0.7, else at value 1 (by 10 pp), each cloth's states alike; noise
    sigma 1 on each run. The true headroom is 10 * 0.3 = 3 pp; the interval of 200 such data sets should hold it in
    about 95 % of them (measured: 93.5 % and 94.5 %; a bootstrap over states rather than cloths held it in 84.5 %
    with two states per cloth)."""
    rng = np.random.default_rng(4)
    cloths, hits, trials = 40, 0, 200
    labels = np.repeat(np.arange(cloths), states_per_cloth)
    for _ in range(trials):
        best_at = (rng.random(cloths) >= 0.7).astype(int)[labels]
        truth = np.zeros((len(labels), 3))
        truth[np.arange(len(labels)), best_at] = 10.0
        truth += rng.normal(0.0, 5.0, (len(labels), 1))  # the cloth's own level, the same for every value
        first, replicate = noisy_pair(truth, rng, 1.0)
        res = headroom(first, replicate, labels, rng, resamples=1000)
        hits += res.low <= 3.0 <= res.high
    assert 0.88 <= hits / trials <= 0.99


def test_refuses_matrices_that_do_not_fit() -> None:
    rng = np.random.default_rng(5)
    with pytest.raises(ValueError, match="same"):
        headroom(np.zeros((3, 2)), np.zeros((3, 3)), [0, 1, 2], rng)
    with pytest.raises(ValueError, match="one per state"):
        headroom(np.zeros((3, 2)), np.zeros((3, 2)), [0, 1], rng)
    with pytest.raises(ValueError, match="finite"):
        headroom(np.array([[0.0, np.nan]]), np.zeros((1, 2)), [0], rng)


def write_runs(path: Path, gains: dict[str, list[list[float | None]]], values: list[float]) -> None:
    """A per-run CSV of the crumpled distribution: state -> [first gains per value, replicate gains per value]."""
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=RUN_COLUMNS)
        writer.writeheader()
        for state, runs in gains.items():
            for replicate, row in enumerate(runs):
                for value, gain in zip(values, row):
                    writer.writerow({"physics": "train", "parameter": "lift_height_m", "distribution": "crumpled",
                                     "state": state, "cloth": state, "preset": "normal", "seed": 0, "step": 0,
                                     "actor": "scripted", "value": f"{value:g}", "replicate": replicate,
                                     "start_coverage": "0.3", "coverage_after": "",
                                     "gain_pp": "" if gain is None else f"{gain}",
                                     "problem": "exploded" if gain is None else ""})


def test_rendered_tables_come_from_the_csv_and_drop_states_with_a_failed_run(tmp_path: Path) -> None:
    gains = {f"s{i}": [[10.0, 0.0], [10.0, 0.0]] for i in range(6)}
    gains |= {f"t{i}": [[0.0, 10.0], [0.0, 10.0]] for i in range(4)}
    gains["broken"] = [[5.0, None], [5.0, 1.0]]
    path = tmp_path / "headroom.csv"
    write_runs(path, gains, [0.1, 0.3])
    rows = list(csv.DictReader(path.open()))
    values, keys, _cloths, first, _rep, dropped = matrices(rows)
    assert values == [0.1, 0.3] and len(keys) == 10 and first.shape == (10, 2) and dropped == 1
    [summary] = summarise(rows)
    assert summary["best_fixed_value"] == 0.1 and summary["headroom_pp"] == pytest.approx(4.0)
    assert summary["dropped_states"] == 1
    text = render_headroom(path)
    assert "| crumpled | scripted | 10 (10), 1 dropped | 0.1 | +6.0 | +10.0 | +4.0 |" in text
    assert "0.1: 6, 0.3: 4" in text and "lift_height_m, train physics" in text
    assert render_headroom(path) == text, "the bootstrap is seeded: the same CSV renders the same tables"


def test_refuses_a_csv_that_is_not_the_benches(tmp_path: Path) -> None:
    path = tmp_path / "other.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not the headroom bench's"):
        render_headroom(path)
