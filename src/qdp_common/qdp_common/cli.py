"""The command-line contract every qdp entry point follows (ROS-free, no torch).

- What the user typed is wrong (an argument, a value, a named file or directory that is missing or malformed):
  exit code 2 and ONE line on stderr, `prog: error: --count: -1 is not allowed; expected an integer >= 1`.
- A failure at run time: exit code 1 and one line, `prog: error: ...`.
- No traceback, unless `QDP_DEBUG=1` is set in the environment (then an error is raised as it happened).
- Every argument and every named file is checked before any work starts. With `QDP_CHECK_ONLY=1` in the
  environment a command checks them and returns 0 without doing anything else (a test and diagnostic hook:
  "would these arguments be accepted?").
- Nothing half-written is left behind: outputs are written into a temporary sibling and renamed into place when
  complete (`staged`), so a failure or Ctrl-C leaves the output directory as it was.

`ArgumentParser` prints argparse's errors as that one line (exit 2; `--help` is argparse's); the `type=`
validators below (`positive_int`, `readable_file`, `output_dir`, ...) raise argparse.ArgumentTypeError worded
"VALUE is not allowed; expected WHAT", which argparse reports with the argument's name. `entry_point(prog)`
wraps a `main(argv) -> int` so that UsageError / RunError (and any unexpected exception) become that line and
exit code, and argparse's SystemExit becomes a return value.
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

DEBUG_ENV = "QDP_DEBUG"
"""Set to 1 to get the traceback of an error instead of its one line."""
CHECK_ONLY_ENV = "QDP_CHECK_ONLY"
"""Set to 1 to check a command's arguments and named files, then exit 0 before any real work."""
USAGE_EXIT = 2
RUNTIME_EXIT = 1
INTERRUPTED_EXIT = 130
"""128 + SIGINT, what a shell reports for a command stopped by Ctrl-C."""


class CommandError(Exception):
    """An error a command reports as one line on stderr with `exit_code`."""

    exit_code = RUNTIME_EXIT


class UsageError(CommandError):
    """What the user typed is wrong: an argument's value, or a file or directory it names (exit code 2)."""

    exit_code = USAGE_EXIT

    def __init__(self, argument: str, value: object, allowed: str, detail: str = "") -> None:
        self.argument, self.value, self.allowed = argument, value, allowed
        super().__init__(f"{argument}: {refusal(value, allowed, detail)}")


class RunError(CommandError):
    """A failure while the command runs (exit code 1); the message says what failed and what to do."""


def debug() -> bool:
    """True when QDP_DEBUG=1: errors keep their traceback."""
    return os.environ.get(DEBUG_ENV) == "1"


def check_only() -> bool:
    """True when QDP_CHECK_ONLY=1: a command stops after checking its arguments."""
    return os.environ.get(CHECK_ONLY_ENV) == "1"


def one_line(text: object) -> str:
    """`text` on one line (newlines and runs of blanks become one space)."""
    return " ".join(str(text).split())


def report(prog: str, message: object) -> None:
    """Print `prog: error: message` as one line on stderr."""
    print(f"{prog}: error: {one_line(message)}", file=sys.stderr, flush=True)


def checked(prog: str) -> int:
    """What a command returns under QDP_CHECK_ONLY=1, once its arguments passed: 0, with a line on stdout."""
    print(f"{prog}: arguments checked ({CHECK_ONLY_ENV}=1); nothing run", flush=True)
    return 0


class ArgumentParser(argparse.ArgumentParser):
    """argparse with the contract's error: one line `prog: error: --arg: ...` and exit code 2 (no usage block)."""

    def error(self, message: str) -> NoReturn:
        message = message.removeprefix("argument ")
        if "unrecognized arguments" in message or "the following arguments are required" in message:
            message += f" (see {self.prog} --help)"
        report(self.prog, message)
        raise SystemExit(USAGE_EXIT)


def entry_point(prog: str) -> Callable[[Callable[[list[str] | None], int]], Callable[[list[str] | None], int]]:
    """Decorate `main(argv) -> int`: CommandError -> its one line and exit code, an unexpected exception -> one
    line and 1, Ctrl-C -> 130, argparse's SystemExit -> its code, all returned (QDP_DEBUG=1 re-raises)."""

    def wrap(main: Callable[[list[str] | None], int]) -> Callable[[list[str] | None], int]:
        @functools.wraps(main)
        def run(argv: list[str] | None = None) -> int:
            try:
                return main(argv)
            except SystemExit as exc:
                if exc.code is None or isinstance(exc.code, int):
                    return exc.code or 0
                report(prog, exc.code)
                return RUNTIME_EXIT
            except KeyboardInterrupt:
                if debug():
                    raise
                print(f"{prog}: interrupted", file=sys.stderr, flush=True)
                return INTERRUPTED_EXIT
            except CommandError as exc:
                if debug():
                    raise
                report(prog, exc)
                return exc.exit_code
            except Exception as exc:  # a bug still ends in one line; QDP_DEBUG=1 shows where
                if debug():
                    raise
                report(prog, f"{type(exc).__name__}: {exc} (an unexpected error; {DEBUG_ENV}=1 shows the traceback)")
                return RUNTIME_EXIT

        return run

    return wrap


# ---- type= validators: they raise ArgumentTypeError("VALUE is not allowed; expected ..."), argparse adds the name

def refusal(value: object, allowed: str, detail: str = "") -> str:
    """`VALUE is not allowed (detail); expected ALLOWED`, the value quoted where it is empty or has blanks."""
    shown = value if isinstance(value, str) and value and not any(c.isspace() for c in value) else repr(value)
    why = f" ({detail})" if detail else ""
    return f"{shown} is not allowed{why}; expected {allowed}"


class Refused(argparse.ArgumentTypeError):
    """A validator's refusal of a value: what it was, what is allowed, why (argparse prints it after the name)."""

    def __init__(self, value: str, allowed: str, detail: str = "") -> None:
        self.value, self.allowed, self.detail = value, allowed, detail
        super().__init__(refusal(value, allowed, detail))


def _refuse(text: str, allowed: str, detail: str = "") -> NoReturn:
    raise Refused(text, allowed, detail)


def apply(argument: str, validate: Callable[[str], Any], text: str, shown: str | None = None) -> Any:
    """`validate(text)` outside argparse (a value from a config file, a path resolved from the one given):
    its refusal becomes a UsageError naming `argument` and showing `shown` (default `text`)."""
    try:
        return validate(text)
    except Refused as exc:
        raise UsageError(argument, text if shown is None else shown, exc.allowed, exc.detail) from exc


@contextmanager
def refused_as(argument: str, value: object, allowed: str,
               errors: tuple[type[BaseException], ...] = (ValueError,)) -> Iterator[None]:
    """`errors` raised in the block (a file the argument names is missing or malformed; their message says how)
    become a UsageError naming `argument`, showing `value` and what is allowed."""
    try:
        yield
    except errors as exc:
        plain = isinstance(exc, (ValueError, OSError))  # their messages say what is wrong; a KeyError's is the key
        raise UsageError(argument, value, allowed, one_line(exc if plain else f"{type(exc).__name__}: {exc}")) from exc


def _bounds_text(kind: str, low: float | None, high: float | None, low_open: bool) -> str:
    def show(x: float) -> str:
        return str(x) if isinstance(x, int) else f"{x:g}"

    if low is not None and high is not None:
        return f"{kind} in {'(' if low_open else '['}{show(low)}, {show(high)}]"
    if low is not None:
        return f"{kind} {'>' if low_open else '>='} {show(low)}"
    if high is not None:
        return f"{kind} <= {show(high)}"
    return kind


def integer(low: int | None = None, high: int | None = None) -> Callable[[str], int]:
    """type= for an integer in [low, high] (either bound may be None)."""
    allowed = _bounds_text("an integer", low, high, False)

    def parse(text: str) -> int:
        try:
            value = int(text.strip())
        except ValueError:
            _refuse(text, allowed)
        if (low is not None and value < low) or (high is not None and value > high):
            _refuse(text, allowed)
        return value

    parse.__name__ = "integer"
    return parse


def number(low: float | None = None, high: float | None = None, low_open: bool = False) -> Callable[[str], float]:
    """type= for a finite number in [low, high] ((low, high] with `low_open`)."""
    allowed = _bounds_text("a finite number", low, high, low_open)

    def parse(text: str) -> float:
        try:
            value = float(text.strip())
        except ValueError:
            _refuse(text, allowed)
        too_low = low is not None and (value <= low if low_open else value < low)
        if not math.isfinite(value) or too_low or (high is not None and value > high):
            _refuse(text, allowed)
        return value

    parse.__name__ = "number"
    return parse


positive_int = integer(1)
non_negative_int = integer(0)
positive_float = number(0.0, low_open=True)
non_negative_float = number(0.0)


def choice(allowed: Sequence[str]) -> Callable[[str], str]:
    """type= for one of `allowed` (argparse's `choices=` says the same in its own words)."""
    def parse(text: str) -> str:
        if text not in allowed:
            _refuse(text, f"one of {', '.join(allowed)}")
        return text

    return parse


def readable_file(text: str) -> Path:
    """type= for an existing regular file that can be opened and read."""
    path = Path(text)
    if not text:
        _refuse(text, "a path to an existing file")
    if path.is_dir():
        _refuse(text, "a file", "it is a directory")
    if not path.exists():
        _refuse(text, "an existing file", "it does not exist")
    if not path.is_file():  # a FIFO or a device would block or stream forever
        _refuse(text, "a regular file", "it is a special file")
    try:
        with path.open("rb") as fh:
            fh.read(1)
    except OSError as exc:
        _refuse(text, "a readable file", exc.strerror or str(exc))
    return path


def existing_dir(text: str) -> Path:
    """type= for an existing directory."""
    path = Path(text)
    if not text:
        _refuse(text, "a path to an existing directory")
    if path.exists() and not path.is_dir():
        _refuse(text, "a directory", "it is a file")
    if not path.is_dir():
        _refuse(text, "an existing directory", "it does not exist")
    return path


def _nearest_existing(path: Path) -> Path:
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def writable_dir_problem(path: Path) -> str | None:
    """Why files cannot be created in directory `path` (made if missing), or None if they can: checked by
    creating (and removing) a file in it or its nearest existing ancestor, since root ignores file modes."""
    if path.exists() and not path.is_dir():
        return f"{path} is a file"
    base = _nearest_existing(path)
    if not base.is_dir():
        return f"{base} on its way is a file, not a directory"
    times = base.stat()
    try:
        with tempfile.NamedTemporaryFile(dir=base, prefix=".qdp_write_check."):
            pass
    except OSError as exc:
        return f"cannot create files in {base}: {exc.strerror or exc}"
    try:  # the check leaves the directory as it was (where this user may set its times: its owner's)
        os.utime(base, ns=(times.st_atime_ns, times.st_mtime_ns))
    except OSError:
        pass
    return None


def output_dir(text: str) -> Path:
    """type= for a directory to write into: existing or creatable, and writable (nothing is created here)."""
    if not text:
        _refuse(text, "a directory path")
    problem = writable_dir_problem(Path(text))
    if problem:
        _refuse(text, "a directory that can be created and written", problem)
    return Path(text)


def output_file(text: str) -> Path:
    """type= for a file to write: not a directory, its directory creatable and writable."""
    path = Path(text)
    if not text or text.endswith(("/", os.sep)):
        _refuse(text, "a file path")
    if path.is_dir():
        _refuse(text, "a file path", "it is a directory")
    return _in_writable_parent(text, "a file in a directory that can be created and written")


def new_dir(text: str) -> Path:
    """type= for a directory the command creates: it must not exist yet; its parent creatable and writable."""
    path = Path(text)
    if not text:
        _refuse(text, "a directory path")
    if path.exists():
        _refuse(text, "a new path", "it exists already")
    return _in_writable_parent(text, "a new directory whose parent can be created and written")


def _in_writable_parent(text: str, allowed: str) -> Path:
    problem = writable_dir_problem(Path(text).parent)
    if problem:
        _refuse(text, allowed, problem)
    return Path(text)


def yaml_file(text: str) -> Path:
    """type= for a readable YAML file that parses to a mapping."""
    import yaml

    path = readable_file(text)
    try:
        doc = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        _refuse(text, "a YAML file", f"not valid YAML: {one_line(exc)}")
    if not isinstance(doc, dict):
        _refuse(text, "a YAML file holding a mapping", f"it holds {type(doc).__name__}")
    return path


def loadable_file(load: Callable[[Path], Any], what: str) -> Callable[[str], Path]:
    """type= for a readable file that `load(path)` accepts (e.g. a checkpoint: the loader lives with torch,
    not here); any exception of `load` refuses the value with its message."""
    def parse(text: str) -> Path:
        path = readable_file(text)
        try:
            load(path)
        except Exception as exc:  # whatever the loader says is why the file is refused
            _refuse(text, what, one_line(exc))
        return path

    parse.__name__ = what
    return parse


@contextmanager
def quiet_native_stderr() -> Iterator[None]:
    """Discard what native code writes to file descriptor 2 in the block (pybullet prints its build time there
    on import), so a command's stderr keeps to its one line; Python's own errors still reach sys.stderr after."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


# ---- outputs that appear complete or not at all

def _partial_name(final: Path) -> Path:
    return final.with_name(f".{final.stem}.partial-{os.getpid()}{final.suffix}")


def _make_parents(path: Path) -> list[Path]:
    """mkdir -p `path`'s parent; returns the directories created, deepest first."""
    missing = []
    parent = path.parent
    while not parent.exists():
        missing.append(parent)
        parent = parent.parent
    for directory in reversed(missing):
        directory.mkdir()
    return missing


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


@contextmanager
def staged(final: Path, directory: bool = False) -> Iterator[Path]:
    """Write an output at a temporary sibling of `final` (yielded; made as a directory with `directory`) and put
    it in place when the block ends without an error: a file replaces `final`; a directory's entries are moved
    into `final` (made if missing), each replacing its namesake. On an error or Ctrl-C the temporary and the
    parent directories made for it are removed, so `final`'s directory is left as it was."""
    final = Path(final)
    made = _make_parents(final)
    temp = _partial_name(final)
    _remove(temp)
    try:
        if directory:
            temp.mkdir()
        yield temp
        if not temp.exists():
            raise RunError(f"{final}: nothing was written")
        if directory and final.is_dir():
            for entry in sorted(temp.iterdir()):
                _remove(final / entry.name)
                os.replace(entry, final / entry.name)
            temp.rmdir()
        else:
            os.replace(temp, final)
    except BaseException:
        _remove(temp)
        for parent in made:
            try:
                parent.rmdir()
            except OSError:
                break
        raise
