"""bench/precision_grad.py: how it compares two precisions' gradients, what it refuses, and a run of each method."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from bench_util import load_bench

MVP_YAML = Path(__file__).resolve().parents[1] / "config" / "train_mvp.yaml"


@pytest.fixture(scope="module")
def pg():
    return load_bench("precision_grad")


def test_compare_tells_a_repeated_error_from_one_that_averages_out(pg) -> None:
    g = [{"a.w": torch.tensor([1.0, 0.0]), "b.w": torch.tensor([0.0, 2.0])},
         {"a.w": torch.tensor([0.0, 1.0]), "b.w": torch.tensor([2.0, 0.0])}]
    bias = [{k: v + torch.tensor([0.1, 0.1]) for k, v in x.items()} for x in g]
    noise = [{k: v + s * torch.tensor([0.1, -0.1]) for k, v in x.items()} for x, s in zip(g, (1, -1))]
    same = pg.compare(g, g)
    assert same["all"]["cos_mean"] == pytest.approx(1.0) and same["all"]["rel_err"] == 0.0
    assert same["all"]["coherence"] == 0.0
    assert same["a.w"]["yardstick"] == pytest.approx(0.0) and same["a.w"]["params"] == 2
    assert same["all"]["params"] == 4
    assert pg.compare(g, bias)["all"]["coherence"] == pytest.approx(1.0)
    assert pg.compare(g, noise)["all"]["coherence"] == pytest.approx(0.0, abs=1e-6)
    assert pg.compare(g, bias)["a.w"]["rel_err"] == pytest.approx(np.sqrt(0.02))
    assert pg.cosine(torch.zeros(2), torch.zeros(2)) == 1.0 and pg.cosine(torch.zeros(2), torch.ones(2)) == 0.0
    assert pg.module_of("pick_encoder.downs.0.weight") == "pick_encoder.downs"


def test_a_run_dir_without_a_replay_or_a_bad_batch_count_is_refused(pg, tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        pg.main(["--from-run", str(tmp_path)])
    assert exit_info.value.code == 2 and "replay.npz is missing" in capsys.readouterr().err
    for bad in ("1", "100"):
        with pytest.raises(SystemExit):
            pg.main(["--from-run", str(tmp_path), "--batches", bad])
        assert "--batches must be 2 to 99" in capsys.readouterr().err


def _small_run(tmp_path: Path, config: Path | None, overrides: list[str]) -> Path:
    """A qdp_train run dir (checkpoint.pt, replay.npz) of a small network with 12 random transitions."""
    from qdp_policy.core.learner import Trainer, replay_side_px
    from qdp_policy.core.train_config import load_train_config

    cfg = load_train_config(config, [*overrides, "sdqn.batch_size=4"])
    trainer = Trainer(cfg, tmp_path / "run", config, resume=False)
    side = replay_side_px(cfg)
    rng = np.random.default_rng(0)
    try:
        for _ in range(12):
            trainer.buffer.add(trainer_transition(rng, side, cfg.net.num_theta))
        trainer.save()
    finally:
        trainer.writer.close()
    return tmp_path / "run"


def trainer_transition(rng: np.random.Generator, side: int, num_theta: int):
    from qdp_policy.core.replay import Transition

    uv = lambda: (int(rng.integers(0, side)), int(rng.integers(0, side)))  # noqa: E731
    return Transition(rng.random((side, side), dtype=np.float32), uv(), uv(), int(rng.integers(0, num_theta)),
                      float(rng.random()), rng.random((side, side), dtype=np.float32), np.ones((side, side), bool),
                      np.ones((side, side), bool), False)


@pytest.mark.parametrize(("config", "overrides"), [
    (None, ["net.image_side_px=64", "net.channels=[4,8]", "net.stem_stride=2", "net.crop_px=8",
            "net.crop_channels=[4]", "net.theta_hidden=16"]),
    (MVP_YAML, ["mvp.image_side_px=32", "mvp.channels=[4,8]", "mvp.rotations=2", "mvp.scales=[1.0]",
                "mvp.target_transforms=2"]),
], ids=["qdp", "mvp"])
def test_it_compares_a_small_run_of_each_method(pg, tmp_path, capsys, config, overrides) -> None:
    run = _small_run(tmp_path, config, overrides)
    before = {k: v.clone() for k, v in torch.load(run / "checkpoint.pt", weights_only=True)["net"].items()}
    assert pg.main(["--from-run", str(run), "--batches", "3"]) == 0
    out = capsys.readouterr().out
    result = dict(kv.split("=") for kv in out.strip().splitlines()[-1].removeprefix("RESULT ").split())
    assert result["method"] == ("mvp" if config else "qdp") and result["batches"] == "3"
    assert 0.5 < float(result["cos_all"]) <= 1.0 and float(result["rel_err_all"]) > 0.0, result
    assert {"yardstick_all", "coherence_all", "worst_module", "fp32_ms", "bf16_ms"} <= set(result)
    assert "| all " in out and "error coherence" in out
    assert ("greedy_changed" in result and "TD targets" in out) == (config is None)
    # it reads the run and leaves it as it was
    after = torch.load(run / "checkpoint.pt", weights_only=True)["net"]
    assert all(torch.equal(before[k], after[k]) for k in before)
