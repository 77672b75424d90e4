"""Figures for training and evaluation: learning curves (seed Figs 9–10) and score bars (seed Table 1).

matplotlib is an optional dependency (the `plot` extra); it is imported only when a figure is drawn, and a
missing install is one clear error. Every PNG is written atomically (temp file + rename).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from agent.atomic import atomic_path


class PlotUnavailable(RuntimeError):
    """matplotlib is not installed."""


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise PlotUnavailable("plots need matplotlib: pip install 'firebrigade[plot]'") from exc
    return plt


def save_figure(fig, path: Path) -> Path:
    """Write a matplotlib figure to `path` atomically."""
    path = Path(path)
    try:
        with atomic_path(path, suffix=".png") as tmp:  # matplotlib picks the format from the suffix
            fig.savefig(tmp, dpi=110, bbox_inches="tight")
    finally:
        _pyplot().close(fig)
    return path


def moving_average(values: Sequence[float], window: int) -> np.ndarray:
    """Trailing mean over up to `window` values (shorter at the start), same length as `values`."""
    v = np.asarray(values, dtype=float)
    if len(v) == 0 or window <= 1:
        return v.copy()
    c = np.concatenate([[0.0], np.cumsum(v)])
    idx = np.arange(1, len(v) + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)


def learning_curve(
    path: Path,
    series: dict[str, Sequence[float]],
    *,
    title: str,
    ylabel: str = "score",
    converged: dict[str, int | None] | None = None,
    smooth: int = 5,
    checkpoints: dict[str, Sequence[tuple[int, float]]] | None = None,
) -> Path:
    """One line per named series (score per episode), its moving average, and a marker at convergence.
    With `checkpoints` (episode, greedy score) per series, those are drawn as the solid line with markers and
    the training scores only as their faint moving average."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for k, (name, values) in enumerate(series.items()):
        colour = f"C{k}"
        x = np.arange(1, len(values) + 1)
        greedy = (checkpoints or {}).get(name)
        if greedy:
            ax.plot(x, moving_average(values, smooth), color=colour, alpha=0.35, linewidth=0.9)
            ax.plot([e for e, _ in greedy], [g for _, g in greedy], color=colour, linewidth=1.6, marker="o",
                    markersize=3, label=f"{name} (greedy)")
        else:
            ax.plot(x, values, color=colour, alpha=0.3, linewidth=0.8)
            ax.plot(x, moving_average(values, smooth), color=colour, linewidth=1.6, label=name)
        at = (converged or {}).get(name)
        if at is not None:
            ax.axvline(at, color=colour, linestyle="--", linewidth=1.0)
            ax.annotate(f"converged @ {at}", (at, ax.get_ylim()[0]), color=colour, fontsize=8,
                        xytext=(3, 3 + 10 * k), textcoords="offset points")
    ax.set_xlabel("episode")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def curriculum_curve(
    path: Path,
    lessons: Sequence[tuple[str, Sequence[float], int | None]],
    *,
    title: str = "lesson-by-lesson training",
    smooth: int = 8,
) -> Path:
    """All lessons end to end on one episode axis, lesson boundaries shaded, convergence marked."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.8))
    start = 0
    for k, (name, scores, converged_at) in enumerate(lessons):
        x = np.arange(start + 1, start + len(scores) + 1)
        if k % 2:
            ax.axvspan(start + 0.5, start + len(scores) + 0.5, color="0.93")
        ax.plot(x, scores, color="C0", alpha=0.25, linewidth=0.7)
        ax.plot(x, moving_average(scores, smooth), color="C0", linewidth=1.5)
        if converged_at is not None:
            ax.axvline(start + converged_at, color="C3", linestyle="--", linewidth=0.9)
        ax.text(start + 1, 1.0, name, transform=ax.get_xaxis_transform(), fontsize=7, va="top")
        start += len(scores)
    ax.set_xlabel("episode (all lessons)")
    ax.set_ylabel("score")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def score_bars(
    path: Path,
    scenario: str,
    rows: Sequence[tuple[str, float, float, float]],
) -> Path:
    """Bar per strategy (mean) with its 95% interval, for one scenario."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.4))
    names = [r[0] for r in rows]
    means = np.array([r[1] for r in rows])
    # A score is never negative: a t-interval reaching below 0 is drawn clipped at 0.
    err = np.array([[r[1] - max(r[2], 0.0) for r in rows], [r[3] - r[1] for r in rows]])
    colours = ["C3" if n == "qtable" else "C0" for n in names]
    ax.bar(names, means, yerr=err, color=colours, capsize=3)
    ax.set_ylim(bottom=0.0)
    ax.set_ylabel("legacy score (mean, 95% CI ≥ 0)")
    ax.set_title(scenario)
    ax.tick_params(axis="x", labelrotation=30, labelsize=8)
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)
