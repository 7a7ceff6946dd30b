"""The qdp packages, as their code imports them: the graph flows one way (no cycle), every package.xml declares the
qdp and ROS packages its code imports (else colcon may build them in the wrong order), and every import of another
qdp package inside a function says why it is not at the top of its module."""

from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
ROS_PACKAGES = {"rclpy", "rosidl_parser", "rosidl_runtime_py", "rosbag2_py", "launch", "launch_ros",
                "ament_index_python", "ros2cli"}
"""Python packages that come from ROS packages (a package.xml must name them), besides the message packages."""
ROS_MESSAGE_PACKAGE = re.compile(r"^[a-z0-9_]+_(msgs|srvs|interfaces)$")
DEPEND_TAGS = ("depend", "exec_depend")
@dataclass(frozen=True)
class Import:
    path: Path
    line: int
    package: str
    """Top-level package imported."""
    local: bool
    """Inside a function (not at the top of the module)."""


def is_ros_package(name: str) -> bool:
    return name.startswith("qdp_") or name in ROS_PACKAGES or bool(ROS_MESSAGE_PACKAGE.match(name))


def packages() -> dict[str, Path]:
    """Package name -> its folder, for every package.xml under src/."""
    found = {ET.parse(xml).getroot().findtext("name"): xml.parent for xml in sorted(SRC.glob("*/package.xml"))}
    assert len(found) >= 7, f"expected the qdp packages under {SRC}, found {sorted(found)}"
    return found


def imports_of(folder: Path) -> list[Import]:
    out = []
    for path in sorted(folder.rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        local_ids = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                     for n in ast.walk(f)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            out += [Import(path, node.lineno, n.split(".")[0], id(node) in local_ids) for n in names]
    return out


def declared(folder: Path) -> set[str]:
    root = ET.parse(folder / "package.xml").getroot()
    return {(e.text or "").strip() for tag in DEPEND_TAGS for e in root.iter(tag)}


def dependency_graph() -> dict[str, set[str]]:
    """qdp package -> the qdp packages its code imports (itself left out)."""
    pkgs = packages()
    return {name: {i.package for i in imports_of(folder) if i.package in pkgs and i.package != name}
            for name, folder in pkgs.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle as a list of packages (first == last), or None."""
    state: dict[str, str] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        state[node] = "done"
        stack.pop()
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_find_cycle_finds_a_cycle_and_only_a_cycle() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_the_qdp_packages_import_each_other_without_a_cycle() -> None:
    graph = dependency_graph()
    assert "qdp_perception" in graph["qdp_policy"]  # the graph does see imports
    cycle = find_cycle(graph)
    assert cycle is None, f"import cycle between qdp packages: {' -> '.join(cycle)}"


@pytest.mark.parametrize("name", sorted(packages()))
def test_each_package_xml_declares_what_its_code_imports(name: str) -> None:
    folder = packages()[name]
    needed: dict[str, Import] = {}
    for imp in imports_of(folder):
        if imp.package != name and is_ros_package(imp.package) and imp.package not in sys.stdlib_module_names:
            needed.setdefault(imp.package, imp)
    missing = sorted(set(needed) - declared(folder))
    where = [f"{p} ({needed[p].path.relative_to(SRC)}:{needed[p].line})" for p in missing]
    assert not missing, (f"{name}/package.xml declares no <depend>/<exec_depend> on {', '.join(where)}: add "
                         f"<exec_depend>NAME</exec_depend> for each")


def _has_reason(lines: list[str], line: int) -> bool:
    """A comment on the import's line, or on the line above it or above the block of imports it belongs to."""
    i = line - 1
    if "#" in lines[i]:
        return True
    while i > 0:
        above = lines[i - 1].strip()
        if above.startswith("#"):
            return True
        if not (above.startswith(("import ", "from ")) or above == ""):
            return False
        i -= 1
    return False


def silent_local_imports(name: str) -> list[str]:
    """The function-local imports of other qdp packages in package `name` with no comment saying why."""
    silent = []
    for imp in imports_of(packages()[name]):
        if imp.local and imp.package.startswith("qdp_") and imp.package != name:
            lines = imp.path.read_text().splitlines()
            if not _has_reason(lines, imp.line):
                silent.append(f"{imp.path.relative_to(SRC)}:{imp.line}: {lines[imp.line - 1].strip()}")
    return silent


def test_every_function_local_import_of_another_qdp_package_says_why() -> None:
    # An import inside a function hides a dependency between packages from the module's top (where a cycle would
    # show); each one that stays says why (a heavy import deferred, a process that must not load it).
    silent = [line for name in sorted(packages()) for line in silent_local_imports(name)]
    assert not silent, ("function-local imports of other qdp packages without a comment (on the line or above the "
                        "block) saying why they are not at the module's top:\n" + "\n".join(silent))


def test_the_reason_rule_reads_comments_above_a_block() -> None:
    lines = ["def f():", "    # deferred: torch is heavy", "    import torch", "", "    from qdp_x import y", "    y()"]
    assert _has_reason(lines, 5)
    assert not _has_reason(["def f():", "    from qdp_x import y"], 2)


SIMULATOR = ("qdp_franka_sim", "pybullet", "pybullet_data")
"""What a real cell does not have: the nodes it keeps must not import these."""
REAL_CELL_ROOTS = ("qdp_policy/ros", "qdp_primitives/ros", "qdp_perception/core/self_filter.py")
"""What a real cell keeps (policy_node, primitives_node, the self-filter), as paths under src/<package>/."""


def module_file(name: str) -> Path | None:
    """The source file of qdp module `name` (a module or a package's __init__), None if it is not one."""
    top = name.split(".")[0]
    base = SRC / top / Path(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def modules_imported(path: Path) -> set[str]:
    """Dotted names of everything `path` imports (at its top and inside functions), submodules of a
    `from package import module` included, and the packages above each."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names if module_file(f"{node.module}.{a.name}")}
    return {".".join(n.split(".")[:i]) for n in names for i in range(1, n.count(".") + 2)}


def import_closure(roots: list[Path]) -> dict[str, str]:
    """Every module the files `roots` import, directly or through other qdp modules -> the file that imports it."""
    seen: dict[str, str] = {}
    todo = list(roots)
    done: set[Path] = set()
    while todo:
        path = todo.pop()
        if path in done:
            continue
        done.add(path)
        for name in sorted(modules_imported(path)):
            seen.setdefault(name, str(path.relative_to(SRC)))
            found = module_file(name) if name.startswith("qdp_") else None
            if found is not None:
                todo.append(found)
    return seen


def real_cell_files() -> list[Path]:
    files = []
    for root in REAL_CELL_ROOTS:
        path = SRC / root.split("/")[0] / root
        files += sorted(path.rglob("*.py")) if path.is_dir() else [path]
    return files


def test_the_closure_follows_imports_through_qdp_modules() -> None:
    closure = import_closure([SRC / "qdp_primitives/qdp_primitives/core/executor.py"])
    assert "qdp_franka_sim.core.world" in closure and "pybullet" in closure  # via qdp_franka_sim's modules
    assert closure["pybullet"].startswith("qdp_franka_sim/")


def test_the_nodes_a_real_cell_keeps_import_no_simulator() -> None:
    # policy_node and primitives_node, the modules they import (the self-filter, coverage, planning, the
    # controller, the message conversions) and theirs: nothing reaches the simulator. The simulated camera,
    # sim_node and the in-process executors that drive the simulator (qdp_primitives.core.executor) are the
    # simulation side; tests/test_infra_no_sim.py starts the nodes with the simulator unimportable.
    files = real_cell_files()
    assert len(files) >= 4, f"expected the real cell's node modules under {SRC}, found {files}"
    closure = import_closure(files)
    assert "qdp_perception.core.self_filter" in closure and "qdp_primitives.core.impedance" in closure
    leaks = sorted(f"{name} (imported by {closure[name]})" for name in closure if name.split(".")[0] in SIMULATOR)
    assert not leaks, "the nodes a real cell keeps import the simulator:\n" + "\n".join(leaks)
