"""One evaluation episode, and the files that hold episodes: `episodes.csv` and `moves.csv`.

`qdp_evaluate` writes both (`write_episodes`, `write_moves`); `qdp_compare`, `qdp_report` and the tests read them
(`read_episodes`, `read_moves`). An episode is one method on one seeded cloth, (set, index): the coverages from
the start on, and per move the pick and place, the parameter and the Q3 it was chosen with.

episodes.csv, one row an episode (EPISODE_COLUMNS): method, set, index; `coverages`, the coverage over the flat
area at the start and after each move, space separated, 4 decimals; `thetas`, the parameter of each move (`%g`);
`grasps`, moves whose grasp held; `wall_s`, the episode's time [s]; `actions`, per move `pick x,pick y,place x,
place y` [m], 4 decimals, space separated; `q_values`, the Q3 of each move (4 decimals, `nan` for a method without
one); `stop`, why it ended (qdp_policy.core.stop.STOP_REASONS). Files written before a column existed read
without it (None, or the budget for `stop`).

moves.csv, one row a move: method, set, index and MOVE_COLUMNS (what the executor saw; floats with 6 decimals).
"""

from __future__ import annotations

import csv
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qdp_policy.core.stop import MAX_INTERACTIONS

EPISODE_COLUMNS = ("method", "set", "index", "coverages", "thetas", "grasps", "wall_s", "actions", "q_values", "stop")
"""episodes.csv's columns, in the order qdp_evaluate writes them."""

MOVE_COLUMNS = ("step", "theta", "pick_z_m", "coverage_before", "coverage_after", "grasp", "grasp_distance_m",
                "grasp_tcp_error_m", "release_error_m", "tracking_rms_m", "tracking_max_m", "failure", "home_failure",
                "rejected")
"""moves.csv's columns after method, set and index: one row per interaction (StepInfo's diagnostics)."""


@dataclass(frozen=True)
class Episode:
    """One method's episode on one evaluation cloth (set, index), as run or as read back from episodes.csv."""

    method: str
    cloth_set: str
    index: int
    coverages: np.ndarray
    """(n + 1,) float64 coverage over the flat area at the start and after each of the n moves made."""
    actions: np.ndarray | None = None
    """(n, 4) float64 pick x, pick y, place x, place y [m]; None for files written before the column existed."""
    q_values: np.ndarray | None = None
    """(n,) float64 Q3 of each move made, in the training's scaled reward units (NaN for a method without one:
    MVP, random, scripted); None for files from before the column."""
    thetas: np.ndarray | None = None
    """(n,) float64 the primitive parameter of each move made (its unit is the learnt parameter's)."""
    stop: str = MAX_INTERACTIONS
    """Why the episode ended (qdp_policy.core.stop.STOP_REASONS; files without the column: the budget)."""
    grasps: int | None = None
    """Moves whose grasp held; None where not recorded (an episode cut by a stop rule after the run)."""
    wall_s: float | None = None
    """The episode's wall-clock time [s]; None where not recorded."""
    moves: tuple[dict, ...] = ()
    """Per move what the executor saw (MOVE_COLUMNS, `move_record`), for moves.csv; empty when read back from
    episodes.csv (`read_moves` reads moves.csv)."""

    @property
    def start(self) -> float:
        return float(self.coverages[0])

    @property
    def max_coverage(self) -> float:
        return float(self.coverages.max())

    @property
    def final(self) -> float:
        return float(self.coverages[-1])

    @property
    def improvement(self) -> float:
        """Max coverage within the episode (the start included) - the start: the paper's measure."""
        return float(self.coverages.max() - self.coverages[0])


def move_record(step: int, theta: float, goal, info) -> dict:
    """One interaction's row of moves.csv (MOVE_COLUMNS) from its PrimitiveGoal and qdp_policy.core.env.StepInfo."""
    return {"step": step, "theta": float(theta), "pick_z_m": float(goal.pick_m[2]),
            "coverage_before": info.coverage_before, "coverage_after": info.coverage_after,
            "grasp": int(info.grasp_success), "grasp_distance_m": info.grasp_distance_m,
            "grasp_tcp_error_m": info.grasp_tcp_error_m, "release_error_m": info.release_error_m,
            "tracking_rms_m": info.tracking_rms_m, "tracking_max_m": info.tracking_max_m,
            "failure": info.failure or "", "home_failure": info.home_failure or "", "rejected": info.rejected or ""}


def write_episodes(path: Path, episodes: Iterable[Episode]) -> None:
    """episodes.csv of `episodes`, one row each in their order. Each must carry its grasps and time (as run)."""
    with Path(path).open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(EPISODE_COLUMNS)
        for e in episodes:
            if e.grasps is None or e.wall_s is None or e.actions is None or e.q_values is None or e.thetas is None:
                raise ValueError(f"{e.method} cloth {e.cloth_set} {e.index} lacks the grasps, time, actions, "
                                 "q_values or thetas that episodes.csv holds: only an episode as run is written")
            writer.writerow([e.method, e.cloth_set, e.index, " ".join(f"{c:.4f}" for c in e.coverages),
                             " ".join(f"{t:g}" for t in e.thetas), e.grasps, f"{e.wall_s:.1f}",
                             " ".join(",".join(f"{v:.4f}" for v in a) for a in e.actions),
                             " ".join(f"{q:.4f}" for q in e.q_values), e.stop])


def write_moves(path: Path, episodes: Iterable[Episode]) -> None:
    """moves.csv of `episodes`: one row per move, episode by episode."""
    with Path(path).open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["method", "set", "index", *MOVE_COLUMNS])
        for e in episodes:
            for m in e.moves:
                writer.writerow([e.method, e.cloth_set, e.index,
                                 *(f"{m[k]:.6f}" if isinstance(m[k], float) else m[k] for k in MOVE_COLUMNS)])


def _numbers(text: str | None) -> np.ndarray | None:
    """'0.1 0.2' -> array; an empty or absent column -> None."""
    return np.array([float(x) for x in text.split()]) if text else None


def read_episodes(path: Path, prefix: str = "") -> list[Episode]:
    """Every episode of `path` (an episodes.csv or the --out directory holding it) whose method starts with
    `prefix`, in the file's order. ValueError naming the file (and the line) when it is missing, unreadable or
    not one qdp_evaluate writes."""
    path = Path(path)
    if path.is_dir():
        path = path / "episodes.csv"
    if not path.is_file():
        raise ValueError(f"{path} does not exist: give an evaluation's episodes.csv or its --out directory")
    try:
        with path.open(newline="") as fh:
            return _read_episodes(path, csv.DictReader(fh), prefix)
    except (OSError, csv.Error, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} cannot be read as a CSV file: {exc}") from None


def _fields(path: Path, line: int, row: dict) -> dict[str, str]:
    """A CSV row whose every field is there (DictReader fills a short row with None, keeps a long one's rest
    under None)."""
    if None in row or None in row.values():
        raise ValueError(f"{path} line {line}: {'more' if None in row else 'fewer'} fields than the header's")
    return row


def _read_episodes(path: Path, reader: csv.DictReader, prefix: str) -> list[Episode]:
    missing = {"method", "set", "index", "coverages"} - set(reader.fieldnames or [])
    if missing:
        raise ValueError(f"{path} lacks the columns {sorted(missing)}: not a qdp_evaluate episodes.csv")
    episodes = []
    for line, row in enumerate(reader, start=2):
        row = _fields(path, line, row)
        if not row["method"].startswith(prefix):
            continue
        try:
            index = int(row["index"])
            coverages = np.array([float(x) for x in row["coverages"].split()])
            actions = None
            if row.get("actions"):
                actions = np.array([[float(v) for v in a.split(",")] for a in row["actions"].split()])
                if actions.shape[1] != 4:
                    raise ValueError(f"an action has {actions.shape[1]} values, not 4")
            q_values, thetas = _numbers(row.get("q_values")), _numbers(row.get("thetas"))
            grasps = int(row["grasps"]) if row.get("grasps") else None
            wall_s = float(row["wall_s"]) if row.get("wall_s") else None
        except ValueError as exc:
            raise ValueError(f"{path} line {line}: {exc}") from None
        if coverages.size == 0 or not np.isfinite(coverages).all():
            raise ValueError(f"{path} line {line}: the coverages must be one or more finite numbers")
        episodes.append(Episode(row["method"], row["set"], index, coverages, actions, q_values,
                                thetas, row.get("stop") or MAX_INTERACTIONS, grasps, wall_s))
    return episodes


def read_moves(path: Path, prefix: str = "") -> list[dict]:
    """The rows (column -> text) of the moves.csv in `path` (an evaluation's --out directory, or a file beside
    it) whose method starts with `prefix`; ValueError naming the file when it is missing or not one."""
    path = Path(path)
    path = (path if path.is_dir() else path.parent) / "moves.csv"
    if not path.is_file():
        raise ValueError(f"{path} does not exist: an evaluation without moves.csv; re-run it for --executor")
    try:
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            if not {"method", "grasp_distance_m", "failure"} <= set(reader.fieldnames or []):
                raise ValueError(f"{path} is not a qdp_evaluate moves.csv")
            rows = [_fields(path, line, r) for line, r in enumerate(reader, start=2)]
    except (OSError, csv.Error, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} cannot be read as a CSV file: {exc}") from None
    return [r for r in rows if r["method"].startswith(prefix)]
