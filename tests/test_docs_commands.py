"""Every command the README and docs/ give runs as written: each `.venv/bin/PROGRAM ...` line of their fenced code
blocks is parsed by PROGRAM's own argument parser (a wrong flag or a missing argument fails here, nothing runs),
each `bash scripts/...` names a script that exists, and each relative link between the pages resolves. The
`ros2 ...` workflow of docs/ros2_cli.md is run for real by tests/test_ros2cli_*.py.

And every name the pages give in code (spans and fenced blocks) exists in the code: a command is a console script
(setup.py entry points), `scripts/*.sh` or `bench/*.py`; its options are its own parser's (argparse, read from
the program itself; a `case` pattern of a script), an option named alone is one of some qdp command's; an
environment variable is read or set in src/ or scripts/; a repository path exists (`core/x.py`: in some
package); a dotted `qdp_pkg.module.Name` is defined there. EXTERNAL lists what the pages name on purpose that qdp
does not provide."""

from __future__ import annotations

import ast
import json
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from fnmatch import fnmatch
from functools import cache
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


# --- every name the pages give exists in the code ---------------------------------------------------------------
SRC = REPO / "src"
TOP = {"src", "config", "docs", "bench", "tests", "scripts", "models", "results", ".ci"}
"""The first folders of the repository's paths (runs/, outputs/ and .venv/ hold what commands write)."""
WRITTEN = {"runs", "outputs", ".venv", ".", ".."}
OUTPUT_OPTIONS = {"--out", "-o", "--output", "--run-dir", "--export", "--bag"}
"""Options whose path a command writes."""
EXTENSIONS = {"py", "sh", "yaml", "md", "xml", "pt", "csv", "json", "toml", "txt", "ini", "png", "h"}
ENV_PREFIXES = ("QDP_", "ROS_", "RMW_", "RAY_", "OMP_", "CUDA_", "AMENT_", "FASTDDS_", "FASTRTPS_")
ROS_ARGS = {"--ros-args", "-p", "--param", "--params-file", "-r", "--remap", "--log-level", "-e", "--enclave"}
"""rcl's own arguments, after `--ros-args` (every node takes them)."""
EXTERNAL = {
    "ROS_SECURITY_ENABLE": "DDS Security's switch: the pages say the wheels' FastDDS lacks it",
    "ATEN_CPU_CAPABILITY": "torch's own kernel choice, set by hand to compare machines",
    "ONEDNN_MAX_CPU_ISA": "oneDNN's own instruction-set cap, set by hand to compare machines",
    "fastrtps/config.h": "a header of the FastDDS the wheels install, not of this repository",
    "ROS_DOMAIN_ID": "the ROS middleware's own (the domain); qdp's processes inherit it",
    "OMP_NUM_THREADS": "OpenMP's own (torch's CPU threads)",
    "RAY_AUTH_TOKEN": "Ray's own (the cluster's token)",
    "-DSECURITY": "FastDDS's CMake switch for DDS Security, which a deployment must build",
}
"""Names the pages give on purpose that qdp does not provide, each with why."""
EXTERNAL_PROGRAMS = {
    "colcon": "the ROS build tool, installed by scripts/setup.sh",
    "ray": "Ray's own command line (`ray start`)",
    "pytest": "pytest's options, which scripts/test.sh passes on",
    "ruff": "the linter",
    "tensorboard": "TensorBoard's absl flags",
}
"""Programs not qdp's that the pages give options of: an option in a paragraph naming one is not checked."""
SUBCOMMAND = {"qdp_report": "qdp_report results"}
"""Programs whose parser comes after a first word."""
DUMP_OPTIONS = r"""
import argparse, json, os, runpy, sys
from importlib.metadata import entry_points
os.environ["QDP_ROS2CLI"] = "1"  # qdp's own ros2, also where a real ros2cli is installed
class Parser(BaseException):
    pass
def parse_known_args(self, args=None, namespace=None):
    raise Parser(self)
argparse.ArgumentParser.parse_known_args = parse_known_args
def walk(parser, path, out):
    out[path] = sorted(parser._option_string_actions)
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                walk(sub, f"{path} {name}", out)
out, scripts = {}, {e.name: e for e in entry_points(group="console_scripts")}
for name in sys.argv[1:]:
    sys.argv = name.split()
    try:
        if name.endswith(".py"):
            sys.path.insert(0, os.path.dirname(os.path.abspath(name)))  # as `python bench/x.py` has it
            runpy.run_path(name, run_name="__main__")
        else:
            scripts[sys.argv[0]].load()()
        out[name] = "returned without parsing its arguments"
    except Parser as found:
        walk(found.args[0], name, out)
    except BaseException as exc:
        out[name] = f"failed before parsing its arguments: {exc!r}"
print(json.dumps(out))
"""


@cache
def console_scripts() -> frozenset[str]:
    """The console scripts of the packages' setup.py entry points."""
    return frozenset(m for setup in SRC.glob("*/setup.py")
                     for m in re.findall(r'"(\w+) = [\w.]+:\w+"', setup.read_text()))


@cache
def options() -> dict[str, frozenset[str] | None]:
    """Each program's options from its own parser: the console scripts (`ros2 VERB SUB` per verb) and bench/*.py
    by argparse, scripts/*.sh from their `case` patterns; None: not checked (test.sh hands its options to pytest)."""
    benches = [str(p.relative_to(REPO)) for p in sorted((REPO / "bench").glob("*.py")) if p.name != "report.py"]
    programs = [SUBCOMMAND.get(name, name) for name in sorted(console_scripts())]
    result = subprocess.run([sys.executable, "-c", DUMP_OPTIONS, *programs, *benches], cwd=REPO,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    dumped = json.loads(result.stdout.splitlines()[-1])
    unread = {name: why for name, why in dumped.items() if isinstance(why, str)}
    assert not unread, f"programs whose options could not be read: {unread}"
    found: dict[str, frozenset[str] | None] = {name: frozenset(o) for name, o in dumped.items()}
    for script in sorted((REPO / "scripts").glob("*.sh")):
        cases = re.findall(r"^\s*((?:--[\w-]+\|?)+)\)", script.read_text(), flags=re.M)
        found[f"scripts/{script.name}"] = frozenset(o for case in cases for o in case.split("|"))
    found["scripts/test.sh"] = None
    return found


@cache
def command_like_names() -> frozenset[str]:
    """What a `qdp_*` word may name: a console script, a package, a model."""
    return console_scripts() | {p.name for p in SRC.iterdir()} | {p.stem for p in (REPO / "models").glob("*.pt")}


@cache
def repo_paths() -> tuple[str, ...]:
    """Every file git knows (tracked, or untracked and not ignored) and every folder above one."""
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                            capture_output=True, text=True, check=True).stdout.split()
    files = [f for f in listed if (REPO / f).exists()]
    return tuple(sorted({*files, *(str(p) for f in files for p in Path(f).parents if str(p) != ".")}))


@cache
def source_words() -> frozenset[str]:
    """Every upper-case word of src/ and scripts/: an environment variable qdp reads or sets is among them."""
    texts = [p.read_text(errors="ignore") for d in ("src", "scripts") for p in (REPO / d).rglob("*")
             if p.is_file() and p.suffix in ("", ".py", ".sh", ".xml", ".yaml")]
    return frozenset(w for text in texts for w in re.findall(r"\b[A-Z][A-Z0-9_]+\b", text))


@dataclass(frozen=True)
class Named:
    """A code span, or a line of a fenced block, and the text around it."""

    where: str
    text: str
    around: str
    """Its paragraph (table, fenced block) and the heading of its section."""


def chunks(text: str) -> list[tuple[int, str]]:
    """(first line number, text) of each paragraph, table, heading and fenced block of a markdown page."""
    out: list[tuple[int, str]] = []
    rows: list[tuple[int, str]] = []
    fence = False
    for number, row in enumerate(text.splitlines(), start=1):
        opens = row.startswith("```") and not fence
        if opens or (not fence and (row.startswith("#") or not row.strip())):
            out += [(rows[0][0], "\n".join(r for _, r in rows))] if rows else []
            rows = []
        if fence or opens or row.strip() and not row.startswith("#"):
            rows.append((number, row))
        elif row.startswith("#"):
            out.append((number, row))
        if row.startswith("```"):
            fence = opens
            if not fence:
                out.append((rows[0][0], "\n".join(r for _, r in rows)))
                rows = []
    return out + ([(rows[0][0], "\n".join(r for _, r in rows))] if rows else [])


def named(page: str, text: str) -> list[Named]:
    """Every code span and every line of a fenced block (its comment dropped) of a page."""
    out, heading = [], ""
    for line, chunk in chunks(text):
        if chunk.startswith("#"):
            heading = chunk
        elif chunk.startswith("```"):
            for i, row in enumerate(chunk.splitlines()[1:-1], start=1):
                row = re.sub(r"(^|\s)#\s.*$", "", row).strip().rstrip("\\").strip()
                out += [Named(f"{page}:{line + i}", row, f"{chunk}\n{heading}")] if row else []
        else:
            out += [Named(f"{page}:{line + chunk.count(chr(10), 0, span.start())}", span[1].strip(),
                          f"{chunk}\n{heading}") for span in re.finditer(r"`([^`]+)`", chunk)]
    return out


def program(words: list[str]) -> tuple[str | None, list[str]]:
    """(program, its arguments) of a command's words; the program None where it is none of qdp's."""
    while words and (re.match(r"[A-Z][A-Z0-9_]*=", words[0]) or words[0] in ("bash", ".venv/bin/python")):
        words = words[1:]
    words = [words[0].removeprefix(".venv/bin/").rstrip(":"), *words[1:]] if words else []
    if words[:2] == ["ros2", "run"] and len(words) > 3 and not words[2].startswith(("-", "[")):
        return program(words[3:])  # ros2 run PKG EXE ARGS
    key = next((k for k in (" ".join(words[:3]), " ".join(words[:2]), " ".join(words[:1])) if k in options()), None)
    return (key, words[len(key.split()):]) if key else (None, words)


def option_words(args: list[str]) -> tuple[list[str], list[str]]:
    """The options among a command's arguments: its own, and the ROS arguments after `--ros-args`."""
    own: list[str] = []
    ros: list[str] = []
    for word in (w.strip("[]()'\"\\|,;") for w in args):
        if word == "--ros-args" or ros:
            ros.append(word)
        elif match := re.fullmatch(r"(--?[A-Za-z][\w-]*\*?)(?:[=:].*)?", word):
            own.append(match[1])
    return own, [w for w in ros if re.fullmatch(r"--?[A-Za-z][\w-]*", w)]


def unknown(option: str, allowed: frozenset[str]) -> bool:
    """`option` is none of `allowed` (`--qos-*`: none starts so)."""
    if option.endswith("*"):
        return not any(a.startswith(option[:-1]) for a in allowed)
    return option not in allowed


def bare_option_problems(item: Named) -> list[str]:
    """An option named without its command (`--with-arm`): an option of one of qdp's commands."""
    allowed = frozenset().union(ROS_ARGS, *(o for o in options().values() if o is not None))
    outside = [p for p in EXTERNAL_PROGRAMS if re.search(rf"(?<![\w/.-]){p}\b", item.around)]
    return [f"{item.where}: `{o}` is an option of none of qdp's commands" for o in option_words(item.text.split())[0]
            if unknown(o, allowed) and not outside and o not in EXTERNAL]


def option_problems(item: Named) -> list[str]:
    """The commands of a line (`a && b`, `a | b`) with a name or an option qdp lacks, or a lone unknown option."""
    if re.fullmatch(r"--?[A-Za-z][\w-]*\*?(?:[=:].*)?", item.text.split()[0].strip("[]")):
        return bare_option_problems(item)
    return [p for command in re.split(r"\s(?:&&|\|\||\||;)\s", item.text) for p in command_problems(item, command)]


def command_problems(item: Named, command: str) -> list[str]:
    """A `qdp_*` command that is none of qdp's; an option its program's parser lacks; an unknown ROS argument."""
    words = command.split()
    name, args = program(words)
    if name is None:
        first = words[0].rstrip(":") if words else ""
        if re.fullmatch(r"qdp_[a-z0-9_]+", first) and first not in command_like_names():
            return [f"{item.where}: `{first}` is no console script (setup.py entry points), package or model"]
        return []
    own, ros = option_words(args)
    allowed = options()[name]
    found = [f"{item.where}: `{o}` is no option of {name}" for o in own if allowed is not None and unknown(o, allowed)]
    return found + [f"{item.where}: `{o}` is no ROS argument ({sorted(ROS_ARGS)})" for o in ros if o not in ROS_ARGS]


def env_problems(item: Named) -> list[str]:
    """Environment variables set (`NAME=...`), expanded (`$NAME`) or named (`QDP_DEBUG`) that qdp never uses."""
    text = item.text
    found = re.findall(r"(?:^|\s)([A-Z][A-Z0-9_]*[A-Z0-9])=", text) + re.findall(r"\$\{?([A-Z][A-Z0-9_]*)", text)
    if re.fullmatch(r"[A-Z][A-Z0-9_]+", text) and text.startswith(ENV_PREFIXES):
        found.append(text)
    return [f"{item.where}: environment variable {v} is read or set nowhere in src/ or scripts/"
            for v in found if v not in source_words() and v not in EXTERNAL]


def path_problems(item: Named) -> list[str]:
    """Repository paths (a glob where a part is a placeholder: `<bag>`, `NAME`, `{a,b}`) that match nothing, and
    `tests/x.py::test_y` whose test is not there."""
    found = []
    words = item.text.split()
    for before, word in zip(["", *words], words):
        if before in OUTPUT_OPTIONS:
            continue  # what the command writes
        word = word.strip("[]()'\",;:").rstrip(".").rsplit("=", 1)[-1]
        path, _, test = word.partition("::")
        path = path.split(":")[0]
        first, ext = path.split("/")[0], path.rsplit(".", 1)[-1] if "." in path.rsplit("/", 1)[-1] else ""
        if ("/" not in path or "://" in path or "..." in path or path.startswith(("/", "~", "$", "<", "-"))
                or first in WRITTEN or (first not in TOP and ext not in EXTENSIONS) or path in EXTERNAL):
            continue
        pattern = re.sub(r"<[^>]*>|\b[A-Z][A-Z0-9_]*\b", "*", path).rstrip("/")
        alternatives = [pattern]
        if braces := re.search(r"\{([^}]*)\}", pattern):
            alternatives = [pattern.replace(braces[0], a) for a in braces[1].split(",")]
        if first not in TOP:  # a path inside a package: core/runner.py, qdp_common/workspace.py
            alternatives = [f"*/{a}" for a in alternatives]
        if not all(any(fnmatch(p, a) for p in repo_paths()) for a in alternatives):
            found.append(f"{item.where}: {path} does not exist in the repository")
        elif test and not re.search(rf"^def {re.escape(test)}\(", (REPO / path).read_text(), flags=re.M):
            found.append(f"{item.where}: {path} has no test {test}")
    return found


def defined(body: list[ast.stmt]) -> dict[str, list[ast.stmt]]:
    """The names a module or class body defines, each with its own body (a class's) or nothing."""
    names: dict[str, list[ast.stmt]] = {}
    for node in body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names[node.name] = node.body if isinstance(node, ast.ClassDef) else []
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update({(a.asname or a.name).split(".")[0]: [] for a in node.names})
        else:
            targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
            names.update({t.id: [] for t in targets if isinstance(t, ast.Name)})
    return names


def module_problems(item: Named) -> list[str]:
    """`qdp_pkg.module.Name` (or `.Class.member`) that the package's source does not define."""
    found = []
    for dotted in re.findall(r"(?<![\w/.-])(qdp_[a-z0-9_]+(?:\.[A-Za-z_]\w*)+)", item.text):
        parts = dotted.split(".")
        where = SRC / parts[0] / parts[0]
        if parts[-1] in EXTENSIONS or not where.is_dir():
            continue
        rest = parts[1:]
        while rest and (where / rest[0]).is_dir():
            where = where / rest.pop(0)
        module = where / f"{rest.pop(0)}.py" if rest and (where / f"{rest[0]}.py").is_file() else where / "__init__.py"
        body = ast.parse(module.read_text()).body if module.is_file() else []
        for name in rest:
            names = defined(body)
            if name not in names:
                found.append(f"{item.where}: {dotted}: {module.relative_to(REPO)} defines no {name}")
                break
            if not (body := names[name]):
                break
    return found


def problems(page: str, text: str) -> list[str]:
    """What the page names that the code does not have."""
    found = []
    for item in named(page, text):
        found += option_problems(item) + env_problems(item) + path_problems(item) + module_problems(item)
    prose = sorted(set(re.findall(r"\bQDP_[A-Z0-9_]+\b", text)) - source_words() - {
        v for p in found for v in re.findall(r"variable (\w+)", p)})
    return found + [f"{page}: environment variable {v} is read or set nowhere in src/ or scripts/" for v in prose]


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(REPO)) for p in PAGES])
def test_every_name_a_page_gives_exists_in_the_code(page: Path) -> None:
    found = problems(str(page.relative_to(REPO)), page.read_text())
    assert not found, "\n".join(found)


@pytest.mark.parametrize(("line", "old", "new", "program"), [
    ("`bash scripts/run.sh --seed 3 --interactions 5", "--interactions", "--max-interactions", "scripts/run.sh"),
    (".venv/bin/qdp_train --run-dir runs/qdp_pnp_g8 --resume", "--resume", "--restart", "qdp_train"),
    ("`qdp_train --run-dir runs/x --workers 62 --ray-address", "--ray-address", "--address", "qdp_train"),
])
def test_a_renamed_readme_option_is_flagged(line: str, old: str, new: str, program: str) -> None:
    readme = (REPO / "README.md").read_text().splitlines()
    number = next(i for i, row in enumerate(readme, start=1) if line in row)
    readme[number - 1] = readme[number - 1].replace(old, new)
    assert problems("README.md", "\n".join(readme)) == [f"README.md:{number}: `{new}` is no option of {program}"]


@pytest.mark.parametrize(("line", "flagged"), [
    ("```\n.venv/bin/qdp_train --run-dir runs/x --resum\n```", "`--resum` is no option of qdp_train"),
    ("`ros2 topic echo /x --onse`", "`--onse` is no option of ros2 topic echo"),
    ("`qdp_evaluate` takes `--with-arms`.", "`--with-arms` is an option of none of qdp's commands"),
    ("`qdp_evaluat --sets normal`", "`qdp_evaluat` is no console script"),
    ("`QDP_DEBUGG=1`", "environment variable QDP_DEBUGG is read or set nowhere"),
    ("`config/trainn.yaml`", "config/trainn.yaml does not exist"),
    ("`core/impedanse.py`", "core/impedanse.py does not exist"),
    ("`qdp_policy.core.stop.StopRules`", "defines no StopRules"),
    ("`.venv/bin/sim_node --ros-args --param-file config/sim.yaml`", "`--param-file` is no ROS argument"),
])
def test_a_name_the_code_lacks_is_flagged(line: str, flagged: str) -> None:
    found = problems("page.md", line)
    assert len(found) == 1 and flagged in found[0], found
