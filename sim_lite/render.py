"""PNG pictures of a sim_lite city, coloured like the RCRS viewer.

Buildings by fieryness: unburnt grey, heating yellow, burning orange, inferno red, water damage blue,
extinguished (minor / moderate / severe) in darkening blue-greys, burnt out black. Refuges are outlined in
green with an "R", hydrants are blue dots on their road, civilians are dots from green (full HP) to black
(dead), brigades are red triangles.

matplotlib is an optional extra (``pip install 'firebrigade[plot]'``): it is imported only when drawing, and
its absence is one clear `RenderError`.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from agent.atomic import atomic_path
from agent.fireview import HP_MAX, FireView
from sim_lite.city import GAS_STATION, HYDRANT, REFUGE, City

FIERYNESS_COLOURS = (
    "#b4b4b4",  # 0 unburnt
    "#f0d23c",  # 1 heating
    "#f08c14",  # 2 burning
    "#c81e14",  # 3 inferno
    "#3c78dc",  # 4 water damage
    "#7896aa",  # 5 minor damage (extinguished)
    "#506478",  # 6 moderate damage
    "#323c46",  # 7 severe damage
    "#000000",  # 8 burnt out
)
ROAD_COLOUR = "#e6e6e6"
REFUGE_EDGE = "#1e9632"
BRIGADE_COLOUR = "#e61e1e"


class RenderError(Exception):
    """Drawing is impossible (matplotlib missing, unwritable output)."""


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
        from matplotlib.collections import PolyCollection
    except ImportError:
        raise RenderError("drawing needs matplotlib: pip install 'firebrigade[plot]'") from None
    return plt, PolyCollection


def civilian_colour(hp: np.ndarray) -> np.ndarray:
    """RGB per civilian: green at full HP fading to black at 0."""
    f = np.clip(np.asarray(hp, dtype=np.float64) / HP_MAX, 0.0, 1.0)
    return np.stack([0.1 * f, 0.8 * f, 0.2 * f], axis=1)


def render_city(city: City, view: FireView, path: str | os.PathLike, *, title: str | None = None, dpi: int = 110) -> Path:
    """Draw `city` in the state `view` into the PNG `path` (written atomically). Returns the path."""
    plt, PolyCollection = _pyplot()
    out = Path(path)
    fig, ax = plt.subplots(figsize=(8, 8))
    try:
        ax.add_collection(PolyCollection(city.road_apexes, facecolors=ROAD_COLOUR, edgecolors="#cccccc", linewidths=0.3))
        fier = np.clip(np.asarray(view.fieryness, dtype=np.int64), 0, 8)
        colours = [FIERYNESS_COLOURS[f] for f in fier]
        refuge = city.building_urn == REFUGE
        edges = [REFUGE_EDGE if r else "#555555" for r in refuge]
        widths = [2.0 if r else 0.4 for r in refuge]
        ax.add_collection(PolyCollection(city.building_apexes, facecolors=colours, edgecolors=edges, linewidths=widths))
        for i in np.flatnonzero(refuge):
            ax.text(*city.building_xy[i], "R", color=REFUGE_EDGE, ha="center", va="center", fontsize=9, weight="bold")
        for i in np.flatnonzero(city.building_urn == GAS_STATION):
            ax.text(*city.building_xy[i], "G", color="#a05000", ha="center", va="center", fontsize=9, weight="bold")
        hyd = city.road_urn == HYDRANT
        if hyd.any():
            ax.scatter(city.road_xy[hyd, 0], city.road_xy[hyd, 1], s=18, c="#1e64ff", marker="o", zorder=3)
        if len(view.civilian_xy):
            # Several civilians in one building: spread them on a small circle so each is visible.
            xy = np.asarray(view.civilian_xy, dtype=np.float64).copy()
            k = np.arange(len(xy))
            xy += np.c_[np.cos(k * 2.4), np.sin(k * 2.4)] * 1500.0 * (k % 7 > 0)[:, None]
            ax.scatter(xy[:, 0], xy[:, 1], s=14, c=civilian_colour(view.civilian_hp), edgecolors="white",
                       linewidths=0.4, zorder=4)
        if len(view.brigade_xy):
            bxy = np.asarray(view.brigade_xy)
            ax.scatter(bxy[:, 0], bxy[:, 1], s=60, c=BRIGADE_COLOUR, marker="^", edgecolors="black",
                       linewidths=0.6, zorder=5)
        pts = np.concatenate([*city.building_apexes, *city.road_apexes])
        pad = 5000.0
        ax.set_xlim(pts[:, 0].min() - pad, pts[:, 0].max() + pad)
        ax.set_ylim(pts[:, 1].min() - pad, pts[:, 1].max() + pad)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(title or f"{city.name}  t={view.time}", fontsize=10)
        from matplotlib.patches import Patch

        names = ("unburnt", "heating", "burning", "inferno", "water damage", "minor damage", "moderate damage",
                 "severe damage", "burnt out")
        handles = [Patch(facecolor=c, edgecolor="#555555", label=n) for c, n in zip(FIERYNESS_COLOURS, names, strict=True)]
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
        try:
            with atomic_path(out, suffix=".tmp.png") as tmp:
                fig.savefig(tmp, dpi=dpi, format="png", bbox_inches="tight")
        except OSError as exc:
            raise RenderError(f"{out}: cannot write the picture ({exc})") from None
    finally:
        plt.close(fig)
    return out
