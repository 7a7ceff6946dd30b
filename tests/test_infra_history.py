"""The product describes the present: no tracked file narrates when something was found or changed (a numbered
work period, "until ..." or "earlier ..." one); that history lives in git's commit messages."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# Built from parts so that this file does not match itself.
WORD = "sess" + "ion"
PATTERN = re.compile(rf"{WORD}s? [0-9]|{WORD}s?-[0-9]|until {WORD}|earlier {WORD}", re.IGNORECASE)


def tracked_text_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, check=True, capture_output=True).stdout
    files = []
    for name in out.decode().split("\0"):
        path = REPO / name
        if name and path.is_file() and not name.startswith("models/") and path.suffix not in {".pt", ".png", ".npz"}:
            files.append(path)
    return files


def history_lines(paths: list[Path]) -> list[str]:
    hits = []
    for path in paths:
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        for number, line in enumerate(text.splitlines(), start=1):
            if PATTERN.search(line):
                where = path.relative_to(REPO) if path.is_relative_to(REPO) else path
                hits.append(f"{where}:{number}: {line.strip()[:100]}")
    return hits


def test_no_tracked_file_narrates_history() -> None:
    hits = history_lines(tracked_text_files())
    assert not hits, "state the fact and its reason instead of when it was found:\n" + "\n".join(hits[:40])


def test_the_check_finds_a_narrating_line(tmp_path: Path) -> None:
    sample = tmp_path / "notes.md"
    sample.write_text(f"A fact.\nMeasured in {WORD} 17, before the fix.\nUntil {WORD} 3 it was slower.\n")
    assert len(history_lines([sample])) == 2
