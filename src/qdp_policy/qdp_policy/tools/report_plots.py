"""The pictures of the results page (qdp_report) and of an evaluation's folder (qdp_evaluate), drawn with OpenCV.

Each function draws one PNG from episodes (qdp_policy.core.episodes.Episode): the same episodes give the same
pixels, which `qdp_report results --check` compares.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from qdp_policy.core.episodes import Episode
from qdp_policy.core.evaluation import INTERACTIONS

COLOURS_BGR = [(40, 160, 40), (200, 80, 30), (30, 30, 200), (150, 60, 150), (0, 150, 200), (90, 90, 90)]
"""The lines' and bars' colours, in the order of their groups (BGR)."""


def _write_png(path: Path, img: np.ndarray) -> None:
    """`img` as the PNG `path`; OSError where OpenCV could not write it (cv2.imwrite only returns False)."""
    if not cv2.imwrite(str(path), img):
        raise OSError(f"OpenCV could not write {path}")


def _wrap(text: str, font: int, scale: float, width: int) -> list[str]:
    """`text` split at spaces into lines no wider than `width` pixels (a longer word keeps a line of its own)."""
    lines: list[str] = []
    for word in text.split(" "):
        if lines and cv2.getTextSize(f"{lines[-1]} {word}", font, scale, 1)[0][0] <= width:
            lines[-1] = f"{lines[-1]} {word}"
        else:
            lines.append(word)
    return lines


def plot_coverage(path: Path, groups: list[tuple[str, list[Episode]]], title: str) -> None:
    """Mean coverage per interaction with a band of one standard error, one line per group, drawn with OpenCV."""
    h, margin, plot_w = 480, 60, 580
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.45
    labels = [f"{label} ({len(eps)})" for label, eps in groups]
    widest = max(cv2.getTextSize(text, font, scale, 1)[0][0] for text in labels)
    legend = min(max(widest + 24, 260), 560)
    w = margin + plot_w + legend
    legend_lines = [_wrap(text, font, scale, legend - 24) for text in labels]
    img = np.full((h, w, 3), 255, np.uint8)
    x_of = lambda i, n: int(margin + i / max(n - 1, 1) * (w - legend - margin))
    y_of = lambda c: int(h - margin - min(max(c, 0.0), 1.1) / 1.1 * (h - 1.5 * margin))
    n = max(len(e.coverages) for _, eps in groups for e in eps)
    cv2.rectangle(img, (margin, y_of(1.1)), (w - legend, h - margin), (0, 0, 0), 1)
    for tick in range(0, 11, 2):
        cv2.putText(img, f"{tick / 10:.1f}", (12, y_of(tick / 10) + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
        cv2.line(img, (margin, y_of(tick / 10)), (w - legend, y_of(tick / 10)), (225, 225, 225), 1)
    for i in range(n):
        cv2.putText(img, str(i), (x_of(i, n) - 5, h - margin + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.putText(img, "interaction", (margin + plot_w // 2 - 40, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    for k, (_, eps) in enumerate(groups):
        curves = np.array([np.pad(e.coverages, (0, n - len(e.coverages)), mode="edge") for e in eps])
        mean = curves.mean(axis=0)
        se = curves.std(axis=0, ddof=1) / np.sqrt(len(curves)) if len(curves) > 1 else np.zeros(n)
        colour = COLOURS_BGR[k % len(COLOURS_BGR)]
        band = np.array([[x_of(i, n), y_of(mean[i] + se[i])] for i in range(n)]
                        + [[x_of(i, n), y_of(mean[i] - se[i])] for i in reversed(range(n))], np.int32)
        overlay = img.copy()
        cv2.fillPoly(overlay, [band], tuple(int(0.35 * c + 0.65 * 255) for c in colour))
        img = cv2.addWeighted(overlay, 0.6, img, 0.4, 0)
        pts = np.array([[x_of(i, n), y_of(m)] for i, m in enumerate(mean)], np.int32)
        cv2.polylines(img, [pts], False, colour, 2, lineType=cv2.LINE_AA)
        first_line = 50 + sum(18 * len(lines) + 6 for lines in legend_lines[:k])
        for j, line in enumerate(legend_lines[k]):
            cv2.putText(img, line, (w - legend + 12, first_line + 18 * j), font, scale, colour, 1)
    cv2.putText(img, title, (margin, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
    _write_png(path, img)


def plot_thetas(path: Path, groups: list[tuple[str, dict[float, int]]], title: str) -> None:
    """Bars: the share of moves at each parameter value, one colour per group."""
    w, h, margin = 900, 360, 60
    img = np.full((h, w, 3), 255, np.uint8)
    values = sorted({v for _, c in groups for v in c})
    slot = (w - 2 * margin) / max(len(values), 1)
    bar = slot * 0.8 / max(len(groups), 1)
    y_of = lambda share: int(h - margin - share * (h - 2 * margin))
    cv2.line(img, (margin, h - margin), (w - margin, h - margin), (0, 0, 0), 1)
    for tick in (0.0, 0.5, 1.0):
        cv2.putText(img, f"{tick:.1f}", (12, y_of(tick) + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    for j, value in enumerate(values):
        cv2.putText(img, f"{value:g}", (int(margin + j * slot + slot * 0.35), h - margin + 20),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    for k, (label, counts) in enumerate(groups):
        total = sum(counts.values())
        colour = COLOURS_BGR[k % len(COLOURS_BGR)]
        for j, value in enumerate(values):
            x0 = int(margin + j * slot + slot * 0.1 + k * bar)
            cv2.rectangle(img, (x0, y_of(counts.get(value, 0) / total)), (int(x0 + bar) - 2, h - margin), colour, -1)
        cv2.putText(img, f"{label} ({total} moves)", (w - 330, 40 + 22 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1)
    cv2.putText(img, title, (margin, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
    _write_png(path, img)


def plot_curves(path: Path, results: list[Episode]) -> None:
    """An evaluation's coverage.png: mean coverage per interaction, one line per (method, set), on an axis of the
    paper's INTERACTIONS."""
    w, h, margin = 900, 520, 60
    img = np.full((h, w, 3), 255, np.uint8)
    cv2.rectangle(img, (margin, margin // 2), (w - 220, h - margin), (0, 0, 0), 1)
    keys = sorted({(r.method, r.cloth_set) for r in results})
    x_of = lambda i: int(margin + i / INTERACTIONS * (w - 220 - margin))
    y_of = lambda c: int(h - margin - c * (h - 1.5 * margin))
    for tick in range(0, 11, 2):
        cv2.putText(img, f"{tick / 10:.1f}", (10, y_of(tick / 10) + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
        cv2.putText(img, str(tick), (x_of(tick) - 5, h - margin + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    for k, (method, cloth_set) in enumerate(keys):
        curves = [r.coverages for r in results if r.method == method and r.cloth_set == cloth_set]
        n = max(len(c) for c in curves)
        padded = np.array([np.pad(c, (0, n - len(c)), mode="edge") for c in curves])
        mean = padded.mean(axis=0)
        colour = COLOURS_BGR[k % len(COLOURS_BGR)]
        pts = np.array([[x_of(i), y_of(m)] for i, m in enumerate(mean)], np.int32)
        cv2.polylines(img, [pts], False, colour, 2, lineType=cv2.LINE_AA)
        cv2.putText(img, f"{method} / {cloth_set}", (w - 210, 40 + 22 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1)
    cv2.putText(img, "coverage vs interaction (mean)", (margin, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
    _write_png(path, img)
