"""`ros2 interface show`: an interface's definition file, nested types expanded below their fields (one tab
deeper each level, their comments and blank lines left out unless asked), from share/<pkg>/<kind>/ files."""

from __future__ import annotations

import os
import re
from collections.abc import Mapping

from qdp_ros2cli.core.ament import interface_file

PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
              "int64", "uint64", "string", "wstring", "time", "duration"}
_BOUND = re.compile(r"(<=\d+)?(\[[^\]]*\])?$")


def _nested_type(line: str, package: str) -> str | None:
    """'pkg/msg/Name' of the field type on a definition line, None for comments, constants and primitives."""
    code = line.split("#", 1)[0].strip()
    if not code or code == "---":
        return None
    parts = code.split()
    if len(parts) < 2:
        return None
    base = _BOUND.sub("", parts[0])  # string<=10, Point[], Point[<=3], float64[9]
    if base in PRIMITIVES:
        return None
    if "/" in base:
        pkg, name = base.split("/")[0], base.split("/")[-1]
        return f"{pkg}/msg/{name}"
    if base == "Header":
        return "std_msgs/msg/Header"
    return f"{package}/msg/{base}"


def _keep(line: str, comments: bool) -> str | None:
    if comments:
        return line.rstrip()
    code = line.split("#", 1)[0].rstrip()
    return code if code.strip() else None


def show(name: str, all_comments: bool = False, no_comments: bool = False,
         env: Mapping[str, str] = os.environ) -> str:
    """The text `ros2 interface show NAME` prints (without the final newline)."""
    lines = _expand(name, 0, not no_comments, all_comments and not no_comments, env)
    return "\n".join(lines).rstrip("\n")


def _expand(name: str, depth: int, comments: bool, nested_comments: bool, env: Mapping[str, str]) -> list[str]:
    package = name.split("/")[0]
    out = []
    for raw in interface_file(name, env).read_text().splitlines():
        line = _keep(raw, comments)
        if line is None:
            continue
        out.append("\t" * depth + line)
        nested = _nested_type(raw, package)
        if nested is not None:
            out += _expand(nested, depth + 1, nested_comments, nested_comments, env)
    return out
