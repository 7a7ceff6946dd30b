"""The headroom bench's tables from its per-run CSV (bench/adaptation_headroom.py writes it; the results page
renders it with `render_headroom`). ROS-free; the statistic is qdp_policy.core.headroom's."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from qdp_policy.core.headroom import HeadroomResult, headroom

RUN_COLUMNS = ("physics", "parameter", "distribution", "state", "cloth", "preset", "seed", "step", "actor", "value",
               "replicate", "start_coverage", "coverage_after", "gain_pp", "problem")
"""One row per (physics, parameter, distribution, state, value, replicate): replicate 0 is the first run, 1 the
perturbed one; gain_pp = 100 (coverage_after - start_coverage), empty where the run failed (`problem` says why)."""
BOOTSTRAP_SEED = 50
"""The bootstrap's seed: the tables are the same every time they are rendered from the same CSV."""
SUMMARY_COLUMNS = ("physics", "parameter", "distribution", "actor", "states", "cloths", "dropped_states",
                   "best_fixed_value", "best_fixed_first_pp", "best_fixed_replicate_pp", "oracle_pp", "headroom_pp",
                   "headroom_low_pp", "headroom_high_pp", "replicate_abs_diff_pp", "values", "first_best_counts")


def read_runs(path: Path) -> list[dict]:
    """The per-run CSV's rows (RUN_COLUMNS); ValueError naming the file if its header is not that."""
    with Path(path).open(newline="") as fh:
        reader = csv.DictReader(fh)
        if tuple(reader.fieldnames or ()) != RUN_COLUMNS:
            raise ValueError(f"{path}: columns {reader.fieldnames} are not the headroom bench's {list(RUN_COLUMNS)}")
        return list(reader)


def matrices(rows: list[dict]) -> tuple[list[float], list[str], list[str], np.ndarray, np.ndarray, int]:
    """For the rows of one (physics, parameter, distribution, actor): (values, state keys, cloth of each state,
    first (S, V), replicate (S, V) [pp], states dropped for a failed or missing run)."""
    values = sorted({float(r["value"]) for r in rows})
    gains: dict[str, dict[tuple[float, int], float]] = {}
    cloth: dict[str, str] = {}
    for r in rows:
        gain = float(r["gain_pp"]) if r["gain_pp"] else math.nan
        gains.setdefault(r["state"], {})[(float(r["value"]), int(r["replicate"]))] = gain
        cloth[r["state"]] = r["cloth"]
    keys, first, replicate = [], [], []
    for state, by_run in gains.items():
        row = [[by_run.get((v, k), math.nan) for v in values] for k in (0, 1)]
        if np.all(np.isfinite(row)):
            keys.append(state)
            first.append(row[0])
            replicate.append(row[1])
    shape = (len(keys), len(values))
    return (values, keys, [cloth[k] for k in keys], np.array(first).reshape(shape), np.array(replicate).reshape(shape),
            len(gains) - len(keys))


def groups(rows: list[dict]) -> dict[tuple[str, str, str, str], list[dict]]:
    """The rows by (physics, parameter, distribution, actor), in the order they first appear."""
    out: dict[tuple[str, str, str, str], list[dict]] = {}
    for r in rows:
        out.setdefault((r["physics"], r["parameter"], r["distribution"], r["actor"]), []).append(r)
    return out


def summarise(rows: list[dict], seed: int = BOOTSTRAP_SEED) -> list[dict]:
    """One SUMMARY_COLUMNS row per group with at least one complete state."""
    out = []
    for (physics, parameter, distribution, actor), sel in groups(rows).items():
        values, _keys, cloths, first, replicate, dropped = matrices(sel)
        if len(first) == 0:
            continue
        res: HeadroomResult = headroom(first, replicate, cloths, np.random.default_rng(seed))
        out.append({"physics": physics, "parameter": parameter, "distribution": distribution, "actor": actor,
                    "states": res.states, "cloths": res.cloths, "dropped_states": dropped,
                    "best_fixed_value": values[res.best_fixed_index],
                    "best_fixed_first_pp": res.first_means[res.best_fixed_index], "best_fixed_replicate_pp": res.fixed,
                    "oracle_pp": res.oracle, "headroom_pp": res.headroom, "headroom_low_pp": res.low,
                    "headroom_high_pp": res.high, "replicate_abs_diff_pp": res.replicate_abs_diff,
                    "values": " ".join(f"{v:g}" for v in values),
                    "first_best_counts": " ".join(str(c) for c in res.best_counts),
                    "_first_means": res.first_means})
    return out


def write_summary(rows: list[dict], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=SUMMARY_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: f"{v:.3f}" if isinstance(v, float) else v for k, v in row.items()})


def _preset_lines(sel: list[dict]) -> list[str]:
    """Per size preset: the best fixed value on the first runs and its mean gain (does it move with the size?)."""
    lines = []
    for preset in dict.fromkeys(r["preset"] for r in sel):
        values, _k, _c, first, _rep, _d = matrices([r for r in sel if r["preset"] == preset])
        if len(first):
            means = first.mean(axis=0)
            best = int(np.argmax(means))
            lines.append(f"{preset} {values[best]:g} ({means[best]:+.1f} pp, {len(first)} states)")
    return lines


def render_headroom(csv_path: Path | str) -> str:
    """Markdown: per physics and parameter a table of the distributions (the best fixed value and its mean gain on
    the replicate,
    H with its bootstrap interval, the replicates' mean |difference|, how often each value is a state's first-run
    best), then the mean gain per value."""
    rows = read_runs(Path(csv_path))
    summary = summarise(rows)
    parts: list[str] = []
    for physics, parameter in dict.fromkeys((s["physics"], s["parameter"]) for s in summary):
        sel = [s for s in summary if s["physics"] == physics and s["parameter"] == parameter]
        parts.append(f"**{parameter}, {physics} physics**: H = oracle (each state's first-run best value, scored on "
                     "the perturbed replicate) minus the best fixed value (chosen on the first runs), 95 % bootstrap "
                     "over cloths\n")
        parts.append("| distribution | pick and place | states (cloths), dropped for a failed run | best fixed value | "
                     "its gain [pp] | oracle [pp] | H [pp] | 95 % interval [pp] | replicate mean abs diff [pp] | "
                     "first-run best: states per value |")
        parts.append("|---|---|---|---|---|---|---|---|---|---|")
        for s in sel:
            counts = ", ".join(f"{v}: {c}" for v, c in zip(s["values"].split(), s["first_best_counts"].split()))
            dropped = f", {s['dropped_states']} dropped" if s["dropped_states"] else ""
            parts.append(f"| {s['distribution']} | {s['actor']} | {s['states']} ({s['cloths']}){dropped} | "
                         f"{s['best_fixed_value']:g} | {s['best_fixed_replicate_pp']:+.1f} | {s['oracle_pp']:+.1f} | "
                         f"{s['headroom_pp']:+.1f} | {s['headroom_low_pp']:+.1f} .. {s['headroom_high_pp']:+.1f} | "
                         f"{s['replicate_abs_diff_pp']:.1f} | {counts} |")
        parts.append("\n| distribution | mean first-run gain per value [pp] |")
        parts.append("|---|---|")
        for s in sel:
            parts.append(f"| {s['distribution']} | " + ", ".join(
                f"{v}: {m:+.1f}" for v, m in zip(s["values"].split(), s["_first_means"])) + " |")
        by_preset = [r for r in rows if r["physics"] == physics and r["parameter"] == parameter
                     and r["distribution"] == "sizes"]
        if by_preset:
            parts.append("\nsizes, best fixed value per preset: " + "; ".join(_preset_lines(by_preset)))
        parts.append("")
    return "\n".join(parts) if parts else "(no complete state in the headroom CSV yet)\n"
