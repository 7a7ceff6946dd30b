"""Every package imports, and every core module imports on a machine without ROS."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
PY_PACKAGES = sorted(p.parent.name for p in SRC.glob("*/setup.py"))
SENTINEL = "QDP_GUARD_RESULT="

# Runs in a fresh interpreter: refuse rclpy and every *_msgs / *_interfaces package, import the given
# modules from the source tree, report failures and any ROS module that got in anyway.
_GUARD_CODE = r"""
import importlib, importlib.abc, json, sys, traceback

def blocked(name):
    top = name.partition(".")[0]
    return top == "rclpy" or top.endswith(("_msgs", "_interfaces"))

class BlockRos(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if blocked(fullname):
            raise ModuleNotFoundError(f"No module named {fullname!r} (blocked: core must not need ROS)", name=fullname)
        return None

sys.meta_path.insert(0, BlockRos())
sys.path[:0] = json.loads(sys.argv[1])
failures = {}
for name in json.loads(sys.argv[2]):
    try:
        importlib.import_module(name)
    except BaseException:
        failures[name] = traceback.format_exc()
print("QDP_GUARD_RESULT=" + json.dumps({"failures": failures, "leaked": sorted(m for m in sys.modules if blocked(m))}))
"""


def core_modules() -> list[str]:
    """Dotted names of every module under src/<pkg>/<pkg>/core/, found on disk (new ones included)."""
    names = []
    for path in sorted(SRC.glob("*/*/core/**/*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts[1:])  # drop the src/<pkg> directory
        if parts[-1] == "__init__":
            parts.pop()
        names.append(".".join(parts))
    return names


def run_without_ros(modules: list[str], extra_paths: tuple[Path, ...] = ()) -> dict[str, object]:
    source_dirs = [str(p) for p in extra_paths] + [str(SRC / pkg) for pkg in PY_PACKAGES]
    proc = subprocess.run(
        [sys.executable, "-c", _GUARD_CODE, json.dumps(source_dirs), json.dumps(modules)],
        capture_output=True, text=True, timeout=600, cwd=REPO,
    )
    lines = [line for line in proc.stdout.splitlines() if line.startswith(SENTINEL)]
    assert proc.returncode == 0 and lines, f"guard subprocess died (rc {proc.returncode}):\n{proc.stderr[-4000:]}"
    return json.loads(lines[-1][len(SENTINEL):])


@pytest.mark.parametrize("pkg", ["qdp_interfaces", *PY_PACKAGES])
def test_package_imports(pkg: str) -> None:
    module = importlib.import_module(pkg)
    assert Path(module.__file__).resolve().is_relative_to(REPO), (f"{pkg} imported from outside the repo: "
                                                                  f"{module.__file__}")


@pytest.mark.parametrize("sub", ["core", "ros"])
@pytest.mark.parametrize("pkg", PY_PACKAGES)
def test_subpackage_imports_from_source(pkg: str, sub: str) -> None:
    module = importlib.import_module(f"{pkg}.{sub}")
    assert Path(module.__file__).resolve() == (SRC / pkg / pkg / sub / "__init__.py").resolve()


def test_core_discovery_sees_every_package() -> None:
    assert {f"{pkg}.core" for pkg in PY_PACKAGES} <= set(core_modules())


def test_guard_blocks_ros_imports() -> None:
    result = run_without_ros(["rclpy", "std_msgs.msg", "qdp_interfaces.msg", "json"])
    assert set(result["failures"]) == {"rclpy", "std_msgs.msg", "qdp_interfaces.msg"}
    assert result["leaked"] == []


def test_guard_catches_a_module_that_imports_ros_indirectly(tmp_path: Path) -> None:
    (tmp_path / "fake_core.py").write_text("import numpy\nfrom std_msgs.msg import Header\n")
    result = run_without_ros(["fake_core"], extra_paths=(tmp_path,))
    assert list(result["failures"]) == ["fake_core"]
    assert "blocked: core must not need ROS" in result["failures"]["fake_core"]


def test_every_core_module_imports_without_ros() -> None:
    modules = core_modules()
    result = run_without_ros(modules)
    failures = result["failures"]
    assert not failures, "core modules that need ROS or fail to import:\n" + "\n".join(
        f"--- {name}\n{tb}" for name, tb in failures.items()
    )
    assert result["leaked"] == [], f"ROS modules imported by core: {result['leaked']}"


def test_qdp_common_imports_without_ros() -> None:
    # qdp_common is ROS-free as a whole (only its ros/ subpackage may use rclpy), not just its core/.
    pkg_dir = SRC / "qdp_common"
    modules = sorted(
        ".".join(p.relative_to(pkg_dir).with_suffix("").parts).removesuffix(".__init__")
        for p in (pkg_dir / "qdp_common").glob("**/*.py")
        if "ros" not in p.relative_to(pkg_dir / "qdp_common").parts[:-1]
    )
    assert {"qdp_common", "qdp_common.config", "qdp_common.dds", "qdp_common.paths"} <= set(modules)
    result = run_without_ros(modules)
    assert result["failures"] == {}, "\n".join(f"--- {n}\n{tb}" for n, tb in result["failures"].items())
    assert result["leaked"] == [], f"ROS modules imported by qdp_common: {result['leaked']}"
