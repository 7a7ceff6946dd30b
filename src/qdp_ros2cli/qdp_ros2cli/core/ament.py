"""The ament index as ros2cli reads it: packages, their executables, their interface definition files.

A package PKG is installed under the first AMENT_PREFIX_PATH entry holding
`share/ament_index/resource_index/packages/PKG`; its executables are the executable files under
`<prefix>/lib/PKG/` (searched recursively, as `ros2 run` does), its interfaces are listed in
`share/ament_index/resource_index/rosidl_interfaces/PKG` and defined in `share/PKG/{msg,srv,action}/`.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from pathlib import Path

INDEX = Path("share") / "ament_index" / "resource_index"
KINDS = ("msg", "srv", "action")


class CliError(RuntimeError):
    """A user error: printed as one line on stderr, exit code 1 (what ros2cli does with its error strings)."""


def prefixes(env: Mapping[str, str] = os.environ) -> list[Path]:
    """AMENT_PREFIX_PATH's entries in order; this venv's prefix when the variable is unset (nothing sourced)."""
    value = env.get("AMENT_PREFIX_PATH", "")
    entries = [Path(p) for p in value.split(os.pathsep) if p]
    return entries or [Path(sys.prefix)]


def packages(env: Mapping[str, str] = os.environ) -> dict[str, Path]:
    """{package: its prefix} over every prefix (the first prefix wins, as in ament_index_python)."""
    found: dict[str, Path] = {}
    for prefix in prefixes(env):
        marker_dir = prefix / INDEX / "packages"
        if marker_dir.is_dir():
            for marker in marker_dir.iterdir():
                found.setdefault(marker.name, prefix)
    return dict(sorted(found.items()))


def package_prefix(package: str, env: Mapping[str, str] = os.environ) -> Path:
    """The prefix of `package`; CliError "Package 'X' not found" otherwise."""
    for prefix in prefixes(env):
        if (prefix / INDEX / "packages" / package).is_file():
            return prefix
    raise CliError(f"Package '{package}' not found")


def executables(package: str, env: Mapping[str, str] = os.environ) -> list[Path]:
    """Executable files under `<prefix>/lib/<package>/`, recursively, sorted."""
    lib = package_prefix(package, env) / "lib" / package
    found = []
    for dirpath, _dirs, files in os.walk(lib):
        for name in files:
            path = Path(dirpath) / name
            if path.is_file() and os.access(path, os.X_OK):
                found.append(path)
    return sorted(found)


def resolve_executable(package: str, executable: str, env: Mapping[str, str] = os.environ) -> Path:
    """What `ros2 run PACKAGE EXECUTABLE` runs, with ros2cli's errors."""
    paths = [p for p in executables(package, env) if p.name == executable]
    if not paths:
        raise CliError("No executable found")
    if len(paths) > 1:
        raise CliError("Multiple executables found:\n" + "".join(f"- {p}\n" for p in paths).rstrip("\n"))
    return paths[0]


def split_type(name: str, default_kind: str | None = None) -> tuple[str, str, str]:
    """'pkg/msg/Name' (or 'pkg/Name' with `default_kind`) -> (pkg, kind, Name); CliError if malformed."""
    parts = name.split("/")
    if len(parts) == 2 and default_kind:
        parts.insert(1, default_kind)
    if len(parts) != 3 or not all(parts) or parts[1] not in KINDS:
        kinds = default_kind or "/".join(KINDS)
        raise CliError(f"The passed interface type '{name}' is invalid: expected 'package/{kinds}/Name' "
                       f"(e.g. 'std_msgs/msg/String')")
    return parts[0], parts[1], parts[2]


def interfaces(env: Mapping[str, str] = os.environ) -> dict[str, list[str]]:
    """{'msg': ['pkg/msg/Name', ...], 'srv': [...], 'action': [...]} from the rosidl_interfaces index."""
    found: dict[str, set[str]] = {kind: set() for kind in KINDS}
    for package, prefix in packages(env).items():
        resource = prefix / INDEX / "rosidl_interfaces" / package
        if not resource.is_file():
            continue
        for line in resource.read_text().splitlines():
            kind, _, file_name = line.strip().partition("/")
            if kind in found and file_name:
                found[kind].add(f"{package}/{kind}/{Path(file_name).stem}")
    return {kind: sorted(names) for kind, names in found.items()}


def interface_file(name: str, env: Mapping[str, str] = os.environ) -> Path:
    """The .msg/.srv/.action file of 'pkg/kind/Name'; CliError naming what is missing."""
    package, kind, type_name = split_type(name)
    try:
        prefix = package_prefix(package, env)
    except CliError as exc:
        raise CliError(f"Unknown package '{package}' of interface '{name}'") from exc
    path = prefix / "share" / package / kind / f"{type_name}.{kind}"
    if not path.is_file():
        known = sorted(p.stem for p in (path.parent.glob(f"*.{kind}") if path.parent.is_dir() else []))
        raise CliError(f"Unknown interface '{name}': package '{package}' has no {kind} '{type_name}' "
                       f"(its {kind} types: {', '.join(known) or 'none'})")
    return path
