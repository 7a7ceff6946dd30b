"""bench/precision_ab.py: how it scores a learner's decisions against the reference's, and what it refuses."""

from __future__ import annotations

import numpy as np
import pytest

from bench_util import load_bench


@pytest.fixture(scope="module")
def ab():
    return load_bench("precision_ab")


def test_agreement_counts_picks_and_places_within_the_radius_and_equal_thetas(ab) -> None:
    ref = {"pick": np.array([[10, 10], [20, 20], [30, 30], [40, 40]]),
           "place": np.array([[0, 0], [5, 5], [9, 9], [1, 1]]),
           "theta": np.array([0, 1, 2, 3]), "q3": np.array([1.0, 2.0, 3.0, 4.0])}
    other = {"pick": ref["pick"] + np.array([[0, 0], [3, 0], [3, 3], [0, 5]]),  # 0, 3, 4.24, 5 px away
             "place": ref["place"] + np.array([[4, 0], [0, 0], [0, 0], [2, 4]]),  # 4, 0, 0, 4.47 px
             "theta": np.array([0, 1, 0, 0]), "q3": np.array([1.5, 2.0, 2.0, 4.0])}
    got = ab.agreement(other, ref, near_px=4.0)
    assert got == pytest.approx({"pick": 0.5, "place": 0.75, "theta": 0.5, "q3_abs": 0.375})
    assert ab.agreement(ref, ref, near_px=0.0) == pytest.approx({"pick": 1.0, "place": 1.0, "theta": 1.0,
                                                                  "q3_abs": 0.0})


def test_a_run_dir_without_a_replay_is_refused_by_name(ab, tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        ab.main(["--from-run", str(tmp_path), "--updates", "10"])
    assert exit_info.value.code == 2
    assert "replay.npz is missing" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        ab.main(["--from-run", str(tmp_path), "--updates", "3"])
    assert "--updates must be >= 10" in capsys.readouterr().err


def test_it_trains_the_three_learners_on_a_small_run_and_reports_each(ab, tmp_path, capsys) -> None:
    from qdp_policy.core.checkpoint import save_checkpoint
    from qdp_policy.core.nets import QdpNet
    from qdp_policy.core.replay import ReplayBuffer, Transition
    from qdp_policy.core.train_config import load_train_config

    cfg = load_train_config(None, ["net.image_side_px=64", "sdqn.batch_size=8"])
    side, rng = 64, np.random.default_rng(0)
    buffer = ReplayBuffer(24, side)
    for _ in range(24):
        gray = rng.random((side, side), dtype=np.float32)
        buffer.add(Transition(gray, (int(rng.integers(0, side)), int(rng.integers(0, side))),
                              (int(rng.integers(0, side)), int(rng.integers(0, side))),
                              int(rng.integers(0, cfg.net.num_theta)), float(rng.random()), gray,
                              np.ones((side, side), bool), np.ones((side, side), bool), False))
    buffer.save(tmp_path / "replay.npz")
    save_checkpoint(tmp_path / "checkpoint.pt", net_state=QdpNet(cfg.net).state_dict(), net_config=cfg.net,
                    action=cfg.action.spec(cfg.primitives()), counters={"env_steps": 24, "updates": 10},
                    train_config=cfg.to_dict())
    assert ab.main(["--from-run", str(tmp_path), "--updates", "10", "--states", "6"]) == 0
    out = capsys.readouterr().out
    assert "| bf16, seed s " in out and "| fp32, seed s + 1 (yardstick)" in out
    result = dict(kv.split("=") for kv in out.strip().splitlines()[-1].removeprefix("RESULT ").split())
    assert result["fp32_pick_agree"] == result["fp32_place_agree"] == "1.00" and result["fp32_q3_abs"] == "0.0000"
    assert {"bf16_ms", "bf16_loss", "fp32_s1_pick_agree"} <= set(result)
