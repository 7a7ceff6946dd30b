"""The main job (until the node graph exists) runs end to end and writes what it promises."""

from __future__ import annotations

from pathlib import Path

import pytest

from qdp_franka_sim import demo


@pytest.mark.slow
def test_demo_episode_prints_coverage_and_writes_images(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert demo.main(["--seed", "1", "--steps", "1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "step 0: coverage" in out and "step 1:" in out and "improvement" in out
    for tag in ("before", "after"):
        for view in ("kinect", "policy"):
            for kind in ("rgb", "depth"):
                assert (tmp_path / f"{tag}_{view}_{kind}.png").stat().st_size > 1000
