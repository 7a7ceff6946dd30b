"""Every command the README and docs/ give runs as written: each `.venv/bin/PROGRAM ...` line of their fenced code
blocks is parsed by PROGRAM's own argument parser (a wrong flag or a missing argument fails here, nothing runs),
each `bash scripts/...` names a script that exists, and each relative link between the pages resolves. The
`ros2 ...` workflow of docs/ros2_cli.md is run for real by tests/test_ros2cli_*.py."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", REPO / "models" / "README.md", *sorted((REPO / "docs").glob("*.md"))]
NOT_ARGPARSE = {"tensorboard"}  # absl flags, not ours
PARSE_ONLY = r"""
import argparse, sys
from importlib.metadata import entry_points
class Parsed(BaseException):
    pass
original = argparse.ArgumentParser.parse_args
def parse_args(self, args=None, namespace=None):
    original(self, args, namespace)
    raise Parsed()
argparse.ArgumentParser.parse_args = parse_args
name = sys.argv[1]
sys.argv = sys.argv[1:]
found = [e for e in entry_points(group="console_scripts") if e.name == name]
if not found:
    sys.exit(f"no console script {name!r} is installed")
try:
    found[0].load()()
except Parsed:
    sys.exit(0)
sys.exit(f"{name} returned without parsing its arguments")
"""


def commands() -> list[tuple[str, str]]:
    """(page, command line) for every command in a fenced block, continuation lines joined, comments dropped."""
    out = []
    for page in PAGES:
        for block in re.findall(r"```[a-z]*\n(.*?)```", page.read_text(), flags=re.S):
            for line in block.replace("\\\n", " ").splitlines():
                line = line.strip()
                if line.startswith((".venv/bin/", "bash scripts/")):
                    out.append((str(page.relative_to(REPO)), line))
    return out


@pytest.mark.parametrize(("page", "line"), commands(), ids=[f"{p}:{c[:60]}" for p, c in commands()])
def test_a_documented_command_parses(page: str, line: str) -> None:
    argv = shlex.split(line, comments=True)
    if argv[0] == "bash":
        assert (REPO / argv[1]).is_file(), f"{page}: {argv[1]} does not exist"
        return
    program = argv[0].removeprefix(".venv/bin/")
    assert (REPO / ".venv" / "bin" / program).exists(), f"{page}: {program} is not installed in .venv/bin"
    if program in NOT_ARGPARSE or not (REPO / ".venv" / "bin" / program).read_text(errors="ignore").startswith("#!"):
        return
    result = subprocess.run([sys.executable, "-c", PARSE_ONLY, program, *argv[1:]], cwd=REPO, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, f"{page}: `{line}` does not parse:\n{result.stderr[-2000:]}"


def test_the_pages_link_to_files_that_exist() -> None:
    broken = []
    for page in PAGES:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if "://" not in target and not (page.parent / target).exists():
                broken.append(f"{page.relative_to(REPO)} -> {target}")
    assert not broken, broken
