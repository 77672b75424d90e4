"""Civilian health (misc, SIMULATION.md §3) against its formulas and the §3.6 Monte Carlo figures."""

from __future__ import annotations

import numpy as np
import pytest

from agent.fireview import BURNING, HEATING, HP_MAX, INFERNO, MINOR_DAMAGE, UNBURNT
from sim_lite.civilians import (
    BURY,
    COLLAPSE,
    FIRE,
    Civilians,
    MiscParams,
    degree_of,
    draw_brokenness,
    draw_injury,
)

P = MiscParams()


def crowd(n: int, building: int = 0, *, refuge: bool = False, profile: str = "fire_era", n_buildings: int = 2) -> Civilians:
    mask = np.zeros(n_buildings, dtype=bool)
    mask[building] = refuge
    return Civilians(np.arange(n), np.full(n, building), np.zeros((n, 2)), mask, np.zeros(n_buildings, int),
                     profile=profile)


def fier(code: int, n_buildings: int = 2) -> np.ndarray:
    f = np.zeros(n_buildings, dtype=np.int64)
    f[0] = code
    return f


def test_progression_follows_d_plus_k_d2_plus_l_plus_noise() -> None:
    c = crowd(500)
    c.d[:, COLLAPSE] = 40.0
    c.d[:, FIRE] = 100.0
    c.step(np.random.default_rng(0), fier(UNBURNT))
    for col, kind, d0 in ((COLLAPSE, P.collapse, 40.0), (FIRE, P.fire, 100.0)):
        expected = d0 + kind.k * d0 * d0 + kind.l + kind.noise_mean
        got = c.d[:, col]
        assert abs(got.mean() - expected) < 0.01
        assert got.std() == pytest.approx(kind.noise_sd, rel=0.2)
    assert (c.d[:, BURY] == 0).all()  # a zero accumulator does not progress
    damage = np.floor(c.d.sum(axis=1) + 0.5).astype(int)
    np.testing.assert_array_equal(c.damage, damage)
    np.testing.assert_array_equal(c.hp, HP_MAX - damage)


def test_fire_injury_only_in_a_building_on_fire_and_only_under_fire_era() -> None:
    rng = np.random.default_rng(1)
    for code in (UNBURNT, MINOR_DAMAGE):
        c = crowd(100)
        c.step(rng, fier(code))
        assert (c.d == 0).all() and (c.hp == HP_MAX).all()
    for code in (HEATING, BURNING, INFERNO):
        c = crowd(2000)
        c.step(rng, fier(code))
        assert (c.d[:, FIRE] > 0).mean() == pytest.approx(0.7, abs=0.04)  # 30 % draw no injury
    head = crowd(100, profile="head")
    head.step(rng, fier(INFERNO))
    assert (head.d == 0).all()


def test_injury_draw_frequencies_and_amounts() -> None:
    rng = np.random.default_rng(2)
    n = 40000
    out = draw_injury(rng, np.tile(P.fire_probs, (n, 1)), P.fire.amounts)
    for amount, p in zip((0, 5, 20, 100), (0.3, 0.4, 0.2, 0.1), strict=True):
        assert (out == amount).mean() == pytest.approx(p, abs=0.01)
    assert out.mean() == pytest.approx(16.0, abs=0.5)  # §3.3: mean fire injury 16 per step


def _median_death(c: Civilians, f_of_t, steps: int = 300, seed: int = 3) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    death = np.full(c.n, np.inf)
    for t in range(1, steps + 1):
        c.step(rng, f_of_t(t))
        newly = (c.hp <= 0) & np.isinf(death)
        death[newly] = t
    return float(np.median(death)), float(np.isfinite(death).mean())


def test_staying_in_a_burning_building_kills_around_step_25() -> None:
    median, dead = _median_death(crowd(2000), lambda t: fier(BURNING))
    assert 21 <= median <= 29 and dead == 1.0  # §3.6: about 25, 100 % within 300


def test_ten_steps_of_fire_without_a_refuge_kills_around_step_31() -> None:
    median, dead = _median_death(crowd(2000), lambda t: fier(BURNING if t <= 10 else UNBURNT))
    assert 27 <= median <= 36 and dead == 1.0


def test_collapse_slight_and_bury_critical_medians() -> None:
    c = crowd(2000)
    c.d[:, COLLAPSE] = 2.0
    median, _ = _median_death(c, lambda t: fier(UNBURNT))
    assert 250 <= median <= 285  # §3.6: about 267
    c = crowd(2000)
    c.d[:, BURY] = 100.0
    median, _ = _median_death(c, lambda t: fier(UNBURNT))
    assert 73 <= median <= 89  # about 81


def test_dead_civilians_do_not_change() -> None:
    c = crowd(10)
    c.d[:, FIRE] = 20000.0
    c.step(np.random.default_rng(4), fier(INFERNO))
    assert (c.hp == 0).all()
    d = c.d.copy()
    c.step(np.random.default_rng(5), fier(INFERNO))
    np.testing.assert_array_equal(c.d, d)
    assert (c.hp == 0).all()


def test_fire_era_refuge_loses_hp_once_then_damage_is_cleared() -> None:
    c = crowd(5, refuge=True)
    c.d[:, FIRE] = 50.0
    c.step(np.random.default_rng(6), fier(UNBURNT))
    assert (c.hp < HP_MAX).all() and (c.hp > HP_MAX - 60).all()
    assert (c.d == 0).all() and (c.damage == 0).all()
    hp = c.hp.copy()
    c.step(np.random.default_rng(7), fier(UNBURNT))
    np.testing.assert_array_equal(c.hp, hp)


def test_head_refuge_is_frozen() -> None:
    c = crowd(5, refuge=True, profile="head")
    c.d[:, FIRE] = 50.0
    c.step(np.random.default_rng(8), fier(UNBURNT))
    assert (c.hp == HP_MAX).all() and (c.d[:, FIRE] == 50.0).all()


def test_collapse_bands_and_effects() -> None:
    np.testing.assert_array_equal(degree_of(np.array([0, 1, 25, 26, 50, 51, 100])), [0, 1, 1, 2, 2, 3, 3])
    b = draw_brokenness(np.random.default_rng(9), np.zeros(20000, dtype=int))
    assert ((b >= 0) & (b <= 100)).all()
    assert (b <= 10).mean() == pytest.approx(0.4, abs=0.02)  # wood: 40 % class none (mean 0, sd 5)
    # wood fully collapsed: bury rate 1 → buriedness 60 for everyone, and a collapse injury for 82 %
    c = crowd(3000)
    c.apply_collapse(np.random.default_rng(10), np.array([100, 0]), np.array([100, 0]))
    assert (c.buriedness == 60).all()
    assert (c.d[:, COLLAPSE] > 0).mean() == pytest.approx(0.82, abs=0.03)
    assert (c.d[:, BURY] > 0).all()  # bury probabilities sum to 1
