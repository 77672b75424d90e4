"""Hand-built maps and views for the decision tests."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from agent.fireview import NEIGHBOUR_RADIUS_MM, FireConfig, FireView, MapStatic

# Between R/√2 and R for the fire-neighbour radius R: the 4 grid neighbours are neighbours, diagonals are not.
GRID_SPACING_MM = 0.8 * NEIGHBOUR_RADIUS_MM


def make_static(
    xy: Sequence[tuple[float, float]],
    *,
    ids: Sequence[int] | None = None,
    ground_area: Sequence[float] | None = None,
    floors: Sequence[int] | None = None,
    inflammable: Sequence[bool] | None = None,
    bounds: tuple[float, float, float, float] | None = None,
) -> MapStatic:
    n = len(xy)
    return MapStatic.build(
        building_ids=ids if ids is not None else [1000 + i for i in range(n)],
        building_xy=xy,
        ground_area=ground_area if ground_area is not None else [100.0] * n,
        floors=floors if floors is not None else [1] * n,
        material=[0] * n,
        inflammable=inflammable if inflammable is not None else [True] * n,
        bounds=bounds,
    )


def grid_static(rows: int, cols: int, **kwargs) -> MapStatic:
    """rows × cols buildings on a 25 m grid; index = r * cols + c, y grows with r (north)."""
    xy = [(c * GRID_SPACING_MM, r * GRID_SPACING_MM) for r in range(rows) for c in range(cols)]
    return make_static(xy, **kwargs)


def make_view(
    static: MapStatic,
    fieryness: Mapping[int, int] | Sequence[int] | None = None,
    *,
    temperature: Mapping[int, float] | None = None,
    civilians: Sequence[tuple[float, float, int]] = (),
    brigades: Sequence[tuple[float, float, int]] = ((0.0, 0.0, 15000),),
    brigade_ids: Sequence[int] | None = None,
    config: FireConfig | None = None,
    time: int = 1,
) -> FireView:
    """`fieryness`: {index: code} (others 0) or a full sequence. Civilians and brigades: (x, y, hp/water)."""
    n = static.n_buildings
    if fieryness is None or isinstance(fieryness, Mapping):
        fier = np.zeros(n, dtype=np.int64)
        for i, code in (fieryness or {}).items():
            fier[i] = code
    else:
        fier = np.asarray(fieryness, dtype=np.int64)
    temp = np.zeros(n, dtype=np.float64)
    for i, t in (temperature or {}).items():
        temp[i] = t
    civ = np.asarray([(x, y) for x, y, _ in civilians], dtype=np.float64).reshape(-1, 2)
    hp = np.asarray([h for _, _, h in civilians], dtype=np.int64)
    bxy = np.asarray([(x, y) for x, y, _ in brigades], dtype=np.float64).reshape(-1, 2)
    water = np.asarray([w for _, _, w in brigades], dtype=np.int64)
    return FireView(
        static=static,
        time=time,
        fieryness=fier,
        temperature=temp,
        civilian_ids=np.arange(5000, 5000 + len(civilians), dtype=np.int64),
        civilian_xy=civ,
        civilian_building=np.full(len(civilians), -1, dtype=np.int64),
        civilian_hp=hp,
        civilian_damage=np.where(hp < 10000, 10, 0).astype(np.int64),
        brigade_ids=np.asarray(brigade_ids if brigade_ids is not None else range(900, 900 + len(brigades)),
                               dtype=np.int64),
        brigade_xy=bxy,
        brigade_water=water,
        config=config or FireConfig(),
    )
