"""The camera's image pair (policy_node, coverage_node): colour and depth carry their own stamps (a device stamps
each stream), so they are paired by nearest stamp within `image_pair_tolerance_s`
(qdp_perception.core.intake.nearest_pair), never by equality."""

from __future__ import annotations

import pytest

from qdp_perception.core.intake import nearest_pair
from qdp_perception.core.stream import CameraStreamConfig
from qdp_policy.core.deploy import PolicyNodeConfig

MS = 1_000_000


def test_the_newest_colour_is_paired_with_its_nearest_depth() -> None:
    colour = [0, 500 * MS, 1000 * MS]
    depth = [4 * MS, 504 * MS, 1004 * MS, 1490 * MS]
    assert nearest_pair(colour, depth, 10 * MS) == (2, 2)
    assert nearest_pair(colour[::-1], depth[::-1], 10 * MS) == (0, 1)  # order of arrival does not matter


def test_equal_stamps_still_pair_and_the_nearest_depth_wins() -> None:
    assert nearest_pair([100 * MS], [100 * MS], 0) == (0, 0)
    assert nearest_pair([100 * MS], [92 * MS, 97 * MS, 108 * MS], 10 * MS) == (0, 1)


def test_beyond_the_tolerance_there_is_no_pair_and_an_older_colour_may_have_one() -> None:
    assert nearest_pair([100 * MS], [111 * MS], 10 * MS) is None
    assert nearest_pair([100 * MS], [110 * MS], 10 * MS) == (0, 0)  # the bound is inclusive
    # the newest colour's depth has not come yet: the previous colour and its depth are the newest image
    assert nearest_pair([0, 500 * MS], [4 * MS], 10 * MS) == (0, 0)
    assert nearest_pair([], [4 * MS], 10 * MS) is None and nearest_pair([0], [], 10 * MS) is None


def test_the_sims_stamp_offset_is_inside_the_default_tolerance_and_under_half_a_kinect_frame() -> None:
    offset_s, tolerance_s = CameraStreamConfig().depth_stamp_offset_s, PolicyNodeConfig().image_pair_tolerance_s
    assert 0 < offset_s <= tolerance_s < 0.5 / 30.0
    assert nearest_pair([0, 33 * MS], [round(offset_s * 1e9)], round(tolerance_s * 1e9)) == (0, 0)


def test_a_negative_tolerance_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="image_pair_tolerance_s"):
        PolicyNodeConfig(image_pair_tolerance_s=-0.001)
