"""Coverage from the camera, as a real cell measures it: the paper's r(s) = C(s) / C_max "based on the image pixels".

C(s) is the table area of the cloth pixels of the policy's own view (`observation_coverage`): the depth-based cloth
mask (anything standing above the table, qdp_policy.core.observation), each pixel counted with its footprint
(qdp_common.core.coverage.coverage_from_mask). The arm is shown as bare table first (the self-filter,
`PolicyRunner.observe` with the arm's joint positions), so it never counts as cloth; cloth hidden under the arm
does not count either. Only the centred square the policy sees counts (1.19 m across at the shipped camera's 1 m
height: the workspace and a margin around it).

C_max is the flat cloth's area, which a real cell is told (`cloth_flat_area_m2`): policy_node's parameter of the
same name, the cloth's known width x length, or `covered_area_m2` of one image of it spread flat; 0 takes the size
the `episode` topic gives (the sim's cloth of that episode: the sim draws a new size per episode).
"""

from __future__ import annotations

import math

from qdp_common.core.coverage import coverage_from_mask
from qdp_policy.core.observation import Observation


def observation_coverage(obs: Observation, flat_area_m2: float) -> float:
    """The coverage the camera sees in `obs` (the policy's view, the arm already shown as bare table)."""
    return coverage_from_mask(obs.cloth_mask, obs.depth_m, obs.camera, flat_area_m2)


def cloth_flat_area_m2(configured_m2: float, width_m: float, length_m: float) -> float:
    """C_max [m^2]: `configured_m2` when positive, else `width_m` x `length_m` (the episode's cloth size [m])."""
    if math.isfinite(configured_m2) and configured_m2 > 0:
        return float(configured_m2)
    if math.isfinite(width_m) and math.isfinite(length_m) and width_m > 0 and length_m > 0:
        return float(width_m * length_m)
    raise ValueError(
        f"no flat cloth area to compute coverage from the camera: cloth_flat_area_m2 is {configured_m2:g} and the "
        f"episode gives no cloth size (width {width_m:g} m, length {length_m:g} m); set `-p cloth_flat_area_m2:=AREA` "
        "to the cloth's width x length [m^2] (or qdp_common.core.coverage.covered_area_m2 of an image of it spread "
        "flat)")
