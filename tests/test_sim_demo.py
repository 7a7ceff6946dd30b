"""The simulator's scripted fast-gripper demo (`qdp_sim_demo`) runs end to end and writes what it promises."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from qdp_franka_sim import demo


@pytest.mark.slow
def test_demo_episode_prints_coverage_and_writes_images(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert demo.main(["--seed", "1", "--steps", "1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "step 0: coverage" in out and "step 1:" in out and "improvement" in out
    for tag in ("before", "after"):
        for view, shape in (("kinect", (720, 1280)), ("policy", (128, 128))):
            for kind in ("rgb", "depth"):
                image = cv2.imread(str(tmp_path / f"{tag}_{view}_{kind}.png"), cv2.IMREAD_UNCHANGED)
                assert image is not None and image.shape[:2] == shape
                # table and cloth
                assert len(np.unique(image.reshape(-1, image.shape[-1] if image.ndim == 3 else 1), axis=0)) >= 2
