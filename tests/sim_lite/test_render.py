"""The city picture: a real PNG, RCRS-viewer colours, atomic writes, a clear error without matplotlib."""

from __future__ import annotations

import builtins

import numpy as np
import pytest
from env_cities import line_city

from agent.fireview import FireView
from sim_lite import render


def _view(city, fieryness) -> FireView:
    return FireView(
        static=city.map_static(), time=7, fieryness=np.asarray(fieryness), temperature=np.zeros(city.n_buildings),
        civilian_ids=np.array([1, 2]), civilian_xy=np.array([[5000.0, 17000.0], [5000.0, 17000.0]]),
        civilian_building=np.array([0, 0]), civilian_hp=np.array([10000, 0]), civilian_damage=np.array([0, 0]),
        brigade_ids=np.array([9]), brigade_xy=np.array([[15000.0, 5000.0]]), brigade_water=np.array([100]),
    )


def test_colours_follow_the_viewer() -> None:
    assert len(render.FIERYNESS_COLOURS) == 9
    assert render.FIERYNESS_COLOURS[8] == "#000000"
    np.testing.assert_allclose(render.civilian_colour(np.array([10000, 0])), [[0.1, 0.8, 0.2], [0, 0, 0]])


def test_writes_a_png(tmp_path) -> None:
    pytest.importorskip("matplotlib")
    city = line_city(n_roads=6, building_at=(0, 2, 4), refuge_at=(4,), hydrant_at=(3,), civilians_in=(0,))
    out = render.render_city(city, _view(city, [3, 8, 0]), tmp_path / "sub" / "city.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 2000
    assert sorted(p.name for p in out.parent.iterdir()) == ["city.png"]  # no temp file left behind


def test_missing_matplotlib_is_one_clear_error(monkeypatch) -> None:
    real_import = builtins.__import__

    def no_mpl(name, *args, **kwargs):
        if name.startswith("matplotlib"):
            raise ImportError("no matplotlib here")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_mpl)
    with pytest.raises(render.RenderError, match="matplotlib"):
        render._pyplot()
