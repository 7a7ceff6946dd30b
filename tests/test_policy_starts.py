"""Training and evaluation starts: the size presets and folded cloths a training run draws (StartsConfig), the
evaluation sets built from them (`mixed`, `folded`), and ClothEnv.reset building each in the real PyBullet world."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from qdp_franka_sim.core.config import SIZE_PRESETS
from qdp_policy.core.env import ClothEnv, Start
from qdp_policy.core.evaluation import EVAL_SETS, episode_start
from qdp_policy.core.parameter_runs import FOLD_KINDS
from qdp_policy.core.train_config import StartsConfig, TrainConfig


def test_the_default_start_draws_nothing() -> None:
    rng = np.random.default_rng(3)
    before = rng.bit_generator.state
    assert StartsConfig().draw(rng) is None
    assert rng.bit_generator.state == before  # old runs' random streams stay as they were


def test_presets_and_folds_are_drawn_at_the_configured_rates() -> None:
    starts = StartsConfig(size_presets=("normal", "towel", "large"), folded_fraction=0.25)
    rng = np.random.default_rng(0)
    draws = [starts.draw(rng) for _ in range(4000)]
    presets = Counter(d.preset for d in draws)
    assert set(presets) == {"normal", "towel", "large"}
    assert all(abs(n / 4000 - 1 / 3) < 0.03 for n in presets.values()), presets
    folded = [d.fold for d in draws if d.fold is not None]
    assert abs(len(folded) / 4000 - 0.25) < 0.03
    assert set(folded) == set(FOLD_KINDS)


@pytest.mark.parametrize(("field", "value", "needle"), [
    ("size_presets", ("normal", "huge"), "'huge' is unknown"),
    ("size_presets", (), "is empty"),
    ("folded_fraction", 1.5, "must be in [0, 1]"),
])
def test_bad_starts_are_refused(field: str, value: object, needle: str) -> None:
    with pytest.raises(ValueError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        StartsConfig(**{field: value})


def test_bad_start_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown"):
        Start(preset="huge")
    with pytest.raises(ValueError, match="unknown"):
        Start(fold="twice")


def test_mixed_and_folded_sets_cycle_by_cloth_index_and_own_their_seeds() -> None:
    presets = [episode_start("mixed", i).preset for i in range(2 * len(SIZE_PRESETS))]
    assert presets == list(SIZE_PRESETS) * 2
    assert [episode_start("folded", i).fold for i in range(4)] == list(FOLD_KINDS) * 2
    assert episode_start("normal", 0) is None
    seeds = [seed for _, seed in EVAL_SETS.values()]
    assert len(set(seeds)) == len(seeds)


@pytest.fixture(scope="module")
def env():
    train = TrainConfig()
    with ClothEnv(train.sim_config(), train.primitives(), 64, episode_steps=1) as e:
        yield e


def test_reset_builds_the_start_it_is_given(env: ClothEnv) -> None:
    env.reset(np.random.default_rng(5), start=Start(preset="towel"))
    towel = env.world.cloth_params
    (w_lo, w_hi), (l_lo, l_hi) = SIZE_PRESETS["towel"]
    assert w_lo <= towel.width_m <= w_hi and l_lo <= towel.length_m <= l_hi
    crumpled = env.start_coverage
    env.reset(np.random.default_rng(5), start=Start(preset="towel", fold="half"))
    folded = env.start_coverage
    # a corner laid over the flat cloth covers about half to three quarters of it; a crumple covers far less
    assert 0.4 < folded < 0.95, folded
    assert crumpled < folded
    env.reset(np.random.default_rng(5), start=Start(preset="towel"))
    assert env.start_coverage == pytest.approx(crumpled)  # the same seed and start: the same cloth
