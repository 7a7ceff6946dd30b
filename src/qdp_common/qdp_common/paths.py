"""Where the repository and its config/ directory are: the one place that knows."""

from __future__ import annotations

import os
import sys
from pathlib import Path

CONFIG_DIR_ENV = "QDP_CONFIG_DIR"
"""Environment variable that overrides the config directory (an existing directory)."""

_PACKAGE = "qdp_common"
_REPO_MARKER = Path("src") / _PACKAGE / "package.xml"


def repo_root(start: Path | None = None) -> Path | None:
    """Return the qdp repository root above `start` (default: this file), or None outside a checkout.

    The root is the first ancestor holding src/qdp_common/package.xml. Symlinks are resolved first, so
    this works from the source tree, from a colcon symlink install and from a venv inside the checkout.
    """
    here = (start if start is not None else Path(__file__)).resolve()
    for candidate in (here, *here.parents):
        if (candidate / _REPO_MARKER).is_file():
            return candidate
    return None


def _installed_config_dirs() -> list[Path]:
    """share/qdp_common/config under this interpreter's prefix and every AMENT_PREFIX_PATH entry."""
    prefixes = [sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)]
    return [Path(p) / "share" / _PACKAGE / "config" for p in prefixes if p]


def config_dir() -> Path:
    """Return the directory of the project's config files.

    Order: $QDP_CONFIG_DIR if set; else config/ of the repository this file lives in; else
    share/qdp_common/config installed by colcon (sys.prefix, then AMENT_PREFIX_PATH).
    Raises FileNotFoundError naming every place looked at.
    """
    override = os.environ.get(CONFIG_DIR_ENV)
    if override:
        path = Path(override)
        if not path.is_dir():
            raise FileNotFoundError(f"${CONFIG_DIR_ENV}={override!r} is not a directory; unset it or fix it")
        return path
    root = repo_root()
    candidates = ([root / "config"] if root is not None else []) + _installed_config_dirs()
    for candidate in candidates:
        if candidate.is_dir():
            return candidate
    looked = ", ".join(str(c) for c in candidates)
    raise FileNotFoundError(
        f"qdp config directory not found (looked in {looked}); set ${CONFIG_DIR_ENV} or run scripts/setup.sh"
    )
