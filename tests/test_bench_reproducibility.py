"""bench/reproducibility.py: the comparison with a stored reference, and the reference the repository ships."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "bench" / "reproducibility.py"


@pytest.fixture(scope="module")
def repro():
    spec = importlib.util.spec_from_file_location("bench_reproducibility", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_compare_identical_differs_prefix_and_missing(repro) -> None:
    ref = {"a": repro.layer("h1", [1.0, 2.0], "m"), "b": repro.layer("h2", [1.0, 2.0], "m"),
           "ep": repro.layer("h3", [0.2, 0.3, 0.4, 0.5], "coverage"),
           "ep2": repro.layer("h4", [0.2, 0.3, 0.4, 0.5], "coverage")}
    cur = {"a": repro.layer("h1", [1.0, 2.0], "m"), "b": repro.layer("hX", [1.0, 2.5], "m"),
           "ep": repro.layer("hY", [0.2, 0.3], "coverage"), "ep2": repro.layer("hZ", [0.2, 0.31], "coverage"),
           "new": repro.layer("h5", [1.0], "1")}
    rows = {r["layer"]: r for r in repro.compare(cur, ref)}
    assert rows["a"]["status"] == "identical" and rows["a"]["max_diff"] == 0.0
    assert rows["b"]["status"] == "differs" and rows["b"]["max_diff"] == pytest.approx(0.5)
    assert rows["ep"]["status"] == "identical (prefix)"  # a --quick episode against a full one
    assert rows["ep2"]["status"] == "differs" and rows["ep2"]["max_diff"] == pytest.approx(0.01)
    assert rows["new"]["status"] == "no reference" and math.isnan(rows["new"]["max_diff"])


def test_same_values_other_hash_differs(repro) -> None:
    """The hash covers the whole output; the stored values are a sample, so equal samples do not make a match."""
    rows = repro.compare({"a": repro.layer("h1", [1.0], "m")}, {"a": repro.layer("h2", [1.0], "m")})
    assert rows[0]["status"] == "differs" and rows[0]["max_diff"] == 0.0


def test_math_layers_deterministic_in_process(repro) -> None:
    first, second = repro.math_layers(), repro.math_layers()
    assert first == second
    assert set(first) == {"libm", "numpy f64", "numpy f32"}


def test_digest_sees_dtype_shape_and_last_bit(repro) -> None:
    import numpy as np

    a = np.array([0.1, 0.2, 0.3])
    assert repro.digest(a) == repro.digest(a.copy())
    assert repro.digest(a) != repro.digest(a.astype(np.float32))
    assert repro.digest(a) != repro.digest(a.reshape(3, 1))
    b = a.copy()
    b[1] = np.nextafter(b[1], 1.0)
    assert repro.digest(a) != repro.digest(b)


def test_shipped_reference_has_every_layer(repro) -> None:
    stored = json.loads(repro.REFERENCE.read_text())
    assert stored["format_version"] == repro.FORMAT_VERSION
    assert tuple(stored["layers"]) == repro.LAYERS
    assert {"cpu", "isa", "numpy", "torch", "pybullet"} <= set(stored["machine"])
    for name in ("episode random", "episode qdp"):  # the start plus INTERACTIONS coverages
        assert len(stored["layers"][name]["values"]) == repro.INTERACTIONS + 1
