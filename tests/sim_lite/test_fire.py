"""Fire model unit tests: the §1.8 worked example, each sub-step's rule, determinism, the precomputation cache."""

from __future__ import annotations

import logging
import os

import numpy as np
import pytest
from fire_cities import Box, box_city

from sim_lite import cache
from sim_lite.city import BUILDING, REFUGE
from sim_lite.fire import FireModel, FireParams, fieryness_of, geometry_key, precompute
from sim_lite.geometry import cell_coverage, points_in_polygon, sample_ray_hits, walls_of

# §1.8: the first noise draw of Java Random(1023) is g = 0.178597; inject it by a noise-free burn rate.
WORKED_PARAMS = FireParams(burn_rate_mean=0.178597, burn_rate_sd=0.0)


def model(city, params: FireParams | None = None, seed: int = 0, **kw) -> FireModel:
    return FireModel(city, params or FireParams(), rng=np.random.default_rng(seed), use_cache=False, **kw)


def test_worked_example_step_one():
    m = model(box_city([Box(0, 0, 10)]), WORKED_PARAMS)
    assert m.capacity[0] == pytest.approx(330.0)
    assert m.initial_fuel[0] == pytest.approx(720000.0)
    assert m.pre.wall_area[0] == pytest.approx(90.0)  # closing wall left out
    assert sorted(m.pre.pair_fraction.tolist()) == [1.0, 1.0, 1.0, 1.0]
    m.ignite([0])
    assert m.energy[0] == pytest.approx(23265.0)
    assert m.temperature[0] == pytest.approx(70.5)
    m.step()
    assert m.energy[0] == pytest.approx(28195.3, abs=0.5)
    assert m.temperature[0] == pytest.approx(85.44, abs=0.01)
    assert m.fuel_fraction[0] == pytest.approx(0.98741, abs=1e-5)
    cells = m.air[m.air > 0]
    assert len(cells) == 4 and cells == pytest.approx(36.739, abs=1e-3)
    assert m.fieryness[0] == 1


def test_fieryness_table_top_to_bottom():
    f0 = np.full(10, 100.0)
    t = np.array([50, 50, 50, 50, 10, 10, 10, 10, 10, 50.0])
    fuel = np.array([100, 50, 10, 0, 100, 100, 70, 40, 10, 100.0])
    watered = np.array([0, 0, 0, 0, 0, 1, 0, 0, 0, 0], dtype=bool)
    inflammable = np.array([1, 1, 1, 1, 1, 1, 1, 1, 1, 0], dtype=bool)
    codes = fieryness_of(t, fuel, f0, watered, inflammable, np.full(10, 47.0))
    assert codes.tolist() == [1, 2, 3, 8, 0, 4, 5, 6, 7, 0]


def test_cooling_uses_water_integer_and_keeps_surplus():
    m = model(box_city([Box(0, 0, 10)]))
    m.energy[0] = 1000.0  # T ≈ 3: not on fire, so each water unit removes γ·κ_w = 4
    m.water[0] = 300  # Q = 1200 > E: E -> 0, W -= floor(300·1000/1200) = 250
    m._cool()
    assert m.energy[0] == 0.0 and m.water[0] == 50
    m.energy[0] = 0.0
    m._cool()  # nothing to cool: water stays
    assert m.water[0] == 50
    m.ignite([0])  # on fire: 20 per unit
    e = m.energy[0]
    m._cool()
    assert m.energy[0] == pytest.approx(e - 50 * 20) and m.water[0] == 0


def test_watering_unburnt_building_gives_water_damage():
    m = model(box_city([Box(0, 0, 10)]))
    m.step(np.array([100]))
    assert m.watered[0] and m.fieryness[0] == 4
    assert m.water.dtype.kind == "i"


def test_non_inflammable_never_burns_but_heats():
    city = box_city([Box(0, 0, 10), Box(10000, 0, 10, urn=REFUGE)])
    m = model(city)
    m.ignite([0, 1])
    assert m.energy[1] == 0.0  # ignite() skips non-inflammables
    for _ in range(40):
        m.step()
    assert m.temperature[1] > 47.0  # the shared wall lets heat in ...
    assert m.fieryness[1] == 0 and m.fuel[1] == m.initial_fuel[1]  # ... but it never burns


def test_radiation_offset_drains_a_barely_warm_building():
    m = model(box_city([Box(0, 0, 10)]))
    m.energy[0] = 100.0  # T ≈ 0.3; κσ·A_wall·(T+293)⁴ ≈ 4.6·90 > E: all of it radiates away
    m._radiate()
    assert m.energy[0] == 0.0
    m.energy[0] = 1e5
    expected = 0.011 * 5.6704e-8 * 90.0 * (1e5 / 330 + 293) ** 4
    m._radiate()
    assert m.energy[0] == pytest.approx(1e5 - expected)


def test_air_diffusion_box_with_zero_padding():
    m = model(box_city([Box(0, 0, 50)]))  # 11 × 11 cells
    m.air[5, 5] = 80.0
    m._box = (6, 7, 6, 7)
    m._diffuse()
    assert m.air[5, 5] == 0.0  # α_aa = 1: a cell's own heat leaves
    assert m.air[4:7, 4:7].sum() == pytest.approx(0.86 * 80.0)
    assert m.air[4, 4] == pytest.approx(0.86 * 80.0 / 8)
    m.air[:] = 0.0
    m.air[0, 0] = 80.0  # corner: 5 of 8 neighbours are off-grid, their share is lost
    m._box = (1, 2, 1, 2)
    m._diffuse()
    assert m.air.sum() == pytest.approx(3 * 0.86 * 80.0 / 8)


def test_active_region_matches_full_grid():
    """The active-region bookkeeping must not change the physics: compare with a forced full-grid run."""
    city = box_city([Box(0, 0, 10), Box(14000, 0, 10), Box(0, 30000, 20, 2), Box(60000, 60000, 10)])
    a, b = model(city, seed=3), model(city, seed=3)
    a.ignite([0])
    b.ignite([0])
    full = (1, b.nx + 1, 1, b.ny + 1)
    for _ in range(120):
        a.step()
        b._box = full
        b.step()
    assert np.abs(a.temperature - b.temperature).max() < 1e-3
    assert (a.fieryness == b.fieryness).all()


def test_coverage_half_open_rule():
    ring = np.array([[0, 0], [10000, 0], [10000, 10000], [0, 10000]], dtype=float)
    inside = points_in_polygon(
        np.array([0, 5000, 10000, 5000, 0.0]), np.array([5000, 0, 5000, 10000, 0.0]), ring
    )
    assert inside.tolist() == [True, True, False, False, True]  # min sides count, max sides do not
    ci, cj, p = cell_coverage(ring, 0.0, 0.0, 5000.0, 3, 3)
    assert sorted(zip(ci.tolist(), cj.tolist(), p.tolist(), strict=True)) == [
        (0, 0, 100),
        (0, 1, 100),
        (1, 0, 100),
        (1, 1, 100),
    ]
    shifted = ring + 2500.0  # straddles 9 cells: 25 + 50 + 25 / 50 + 100 + 50 / ...
    ci, cj, p = cell_coverage(shifted, 0.0, 0.0, 5000.0, 3, 3)
    assert p.sum() == 400 and sorted(p.tolist()) == [25, 25, 25, 25, 50, 50, 50, 50, 100]


def test_walls_closing_flag_and_zero_length_dropped():
    ring = np.array([[0, 0], [10000, 0], [10000, 0], [10000, 5000], [0, 5000]], dtype=float)
    w = walls_of([ring])
    assert len(w) == 4 and w.closing.tolist() == [False, False, False, True]
    m = model(box_city([Box(0, 0, 10)]))
    assert m.pre.wall_area[0] == pytest.approx(3 * 30.0)


def test_ray_counts_and_shared_wall_hits():
    """⌈L·rate⌉ rays per wall; every ray from a shared wall hits the neighbour at t = 0 (w = 1/4 for squares).

    Rays from inside B that reach the shared wall meet A's coincident wall at the same distance as B's own;
    the tie goes to the wall first in map order (A's), as in the server, so w_B→A is larger."""
    city = box_city([Box(0, 0, 10), Box(10000, 0, 10)])
    walls = walls_of(city.building_apexes)
    owner, hit, per_b = sample_ray_hits(walls, 0.0025, 200000.0, np.random.default_rng(5))
    assert per_b.tolist() == [100, 100] and len(owner) == 200
    assert np.count_nonzero((owner == 0) & (hit == 1)) == 25
    assert np.count_nonzero((owner == 1) & (hit == 0)) > 25


def test_ray_hits_match_brute_force():
    """The staged search must find exactly the nearest wall a brute-force search over all walls finds."""
    rng = np.random.default_rng(11)
    boxes = [
        Box(float(x), float(y), float(s))
        for x, y, s in zip(
            rng.uniform(0, 150000, 30), rng.uniform(0, 150000, 30), rng.uniform(5, 25, 30), strict=True
        )
    ]
    walls = walls_of(box_city(boxes).building_apexes)
    owner, hit, _ = sample_ray_hits(walls, 0.0025, 200000.0, np.random.default_rng(2))
    import sim_lite.geometry as geo

    stages = geo.RAY_STAGES_MM
    try:
        geo.RAY_STAGES_MM = ()
        owner2, hit2, _ = sample_ray_hits(walls, 0.0025, 200000.0, np.random.default_rng(2))
    finally:
        geo.RAY_STAGES_MM = stages
    assert (owner == owner2).all() and (hit == hit2).all()
    assert 0.2 < np.mean((hit >= 0) & (hit != owner)) < 0.9


def test_determinism_for_a_fixed_seed():
    city = box_city([Box(0, 0, 10), Box(12000, 0, 10), Box(0, 12000, 15), Box(30000, 5000, 10)])

    def run(seed):
        m = model(city, FireParams(ray_seed=seed), seed=seed)
        m.ignite([0])
        for t in range(80):
            m.step(np.array([0, 0, 0, 500]) if t == 40 else None)
        return m.energy.copy(), m.fieryness.copy(), m.pre.link_weight.copy()

    e1, f1, w1 = run(4)
    e2, f2, w2 = run(4)
    assert (e1 == e2).all() and (f1 == f2).all() and (w1 == w2).all()
    e3, _, w3 = run(5)
    assert not np.array_equal(e1, e3)


def test_reset_restores_the_start():
    city = box_city([Box(0, 0, 10), Box(12000, 0, 10)])
    m = model(city)
    m.ignite([0])
    for _ in range(30):
        m.step(np.array([0, 200]))
    m.reset()
    assert (
        m.time == 0 and not m.energy.any() and not m.water.any() and not m.watered.any() and not m.air.any()
    )
    assert (m.fuel == m.initial_fuel).all() and (m.fieryness == 0).all()


def test_from_config_reads_the_map_config(maps_dir):
    p = FireParams.from_config(maps_dir / "test" / "config")
    assert p.burn_rate_mean == 0.15 and p.burn_rate_sd == 0.02 and p.energy_loss == 0.86
    assert p.ray_seed == 1023 and p.ray_rate == 0.0025 and p.max_ray_distance == 200000.0
    assert FireParams.from_config(maps_dir / "test" / "config", gamma=0.21).gamma == 0.21


def test_weights_override():
    city = box_city([Box(0, 0, 10), Box(50000, 0, 10)])
    m = model(city, weights=np.array([[0.0, 0.3], [0.0, 0.0]]))
    assert m.pre.link_src.tolist() == [0] and m.pre.link_weight.tolist() == [0.3]
    m.energy[0] = 1e5
    before = m.energy.copy()
    m._radiate()
    r = before[0] - m.energy[0]
    assert m.energy[1] == pytest.approx(0.3 * r)


# ----------------------------------------------------------------------------------------------- cache
def _city():
    return box_city([Box(0, 0, 10, urn=BUILDING), Box(13000, 0, 12)])


def test_cache_miss_then_hit(tmp_path):
    city = _city()
    key = geometry_key(city, FireParams())
    path = cache.cache_path("fire", key, tmp_path)
    a = precompute(city, cache_dir=tmp_path)
    assert path.is_file()
    mtime = path.stat().st_mtime_ns
    b = precompute(city, cache_dir=tmp_path)
    assert path.stat().st_mtime_ns == mtime  # served from the file, not rewritten
    assert np.array_equal(a.link_weight, b.link_weight) and np.array_equal(a.pair_cell, b.pair_cell)
    assert (a.nx, a.ny, a.min_x) == (b.nx, b.ny, b.min_x)


def test_cache_key_follows_geometry_and_ray_parameters():
    city = _city()
    k = geometry_key(city, FireParams())
    assert geometry_key(city, FireParams(ray_seed=7)) != k
    assert geometry_key(city, FireParams(ray_rate=0.01)) != k
    assert geometry_key(city, FireParams(burn_rate_mean=0.2)) == k  # not a precomputation input
    moved = box_city([Box(0, 0, 10), Box(13001, 0, 12)])
    assert geometry_key(moved, FireParams()) != k


@pytest.mark.parametrize("damage", ["truncate", "garbage", "wrong_key"])
def test_corrupt_cache_is_rebuilt(tmp_path, caplog, damage):
    city = _city()
    good = precompute(city, cache_dir=tmp_path)
    path = cache.cache_path("fire", good.key, tmp_path)
    raw = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "garbage":
        path.write_bytes(raw[:200] + bytes(len(raw) - 200))
    else:
        other = cache.cache_path("fire", geometry_key(city, FireParams(ray_seed=9)), tmp_path)
        precompute(city, FireParams(ray_seed=9), cache_dir=tmp_path)
        path.write_bytes(other.read_bytes())
    with caplog.at_level(logging.WARNING, logger="sim_lite"):
        again = precompute(city, cache_dir=tmp_path)
    assert any("rebuilding" in r.message for r in caplog.records)
    assert np.array_equal(again.link_weight, good.link_weight)
    assert cache.load("fire", good.key, ("grid",), tmp_path) is not None  # rewritten whole


def test_cache_dir_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("FIREBRIGADE_CACHE", str(tmp_path / "c"))
    assert cache.cache_dir() == tmp_path / "c"
    precompute(_city())
    assert list((tmp_path / "c").glob("fire-*.npz"))
    assert not list((tmp_path / "c").glob("*.tmp"))


def test_cache_keeps_a_bounded_number_of_entries(tmp_path, monkeypatch):
    monkeypatch.setattr(cache, "MAX_ENTRIES", 3)
    for k in range(5):
        cache.store("fire", f"k{k}", {"a": np.arange(3)}, tmp_path)
        path = cache.cache_path("fire", f"k{k}", tmp_path)
        os.utime(path, (1000 + k, 1000 + k))
    names = sorted(p.name for p in tmp_path.glob("fire-*.npz"))
    assert len(names) == 3 and "fire-k4.npz" in names and "fire-k0.npz" not in names


def test_a_city_without_buildings_is_refused():
    with pytest.raises(ValueError, match="no buildings"):
        model(box_city([]))


def _fieryness_rules_in_order(t, fuel, f0, watered, inflammable, t_ign) -> np.ndarray:
    """SIMULATION.md §1.6 as written: each rule overwrites the ones before it."""
    from sim_lite.fire import FUEL_HIGH, FUEL_LOW

    out = np.full(len(t), 8, dtype=np.int64)
    out[fuel > 0] = 7
    out[fuel >= FUEL_LOW * f0] = 6
    out[fuel >= FUEL_HIGH * f0] = 5
    full = fuel == f0
    out[full] = np.where(watered[full], 4, 0)
    fire = (t >= t_ign) & (fuel > 0)
    out[fire] = np.where(fuel[fire] >= FUEL_HIGH * f0[fire], 1, np.where(fuel[fire] >= FUEL_LOW * f0[fire], 2, 3))
    out[~inflammable] = 0
    return out


def test_fieryness_codes_follow_the_rules_in_order_on_every_band_edge() -> None:
    from sim_lite.fire import FUEL_HIGH, FUEL_LOW

    rng = np.random.default_rng(7)
    for _ in range(300):
        n = int(rng.integers(1, 40))
        f0 = rng.choice([0.0, 1.0, 3.7, 100.0], n)
        band = rng.integers(0, 6, n)  # full, empty, on each band edge, negative, anywhere
        fuel = np.select([band == 0, band == 1, band == 2, band == 3, band == 4],
                         [f0, 0.0 * f0, FUEL_HIGH * f0, FUEL_LOW * f0, -f0], rng.random(n) * f0)
        t = rng.choice([0.0, 46.9, 47.0, 300.0], n)
        t_ign = rng.choice([47.0, 23.5], n)
        watered, inflammable = rng.random(n) < 0.5, rng.random(n) < 0.8
        got = fieryness_of(t, fuel, f0, watered, inflammable, t_ign)
        assert got.dtype == np.int64
        assert np.array_equal(got, _fieryness_rules_in_order(t, fuel, f0, watered, inflammable, t_ign))


def test_sums_added_whole_give_the_bits_of_the_gather_and_scatter() -> None:
    """Where every building has air cells and radiation links, the exchange and radiation sums are added to
    the energies in one operation; per building through its index they give the same bits."""
    city = box_city([Box(i * 14000.0, j * 14000.0, 10, floors=1 + i, code=j) for i in range(3) for j in range(2)])
    whole, indexed = model(city, seed=5), model(city, seed=5)
    assert whole._pair_every and whole._link_every
    indexed._pair_every = indexed._link_every = False
    for m in (whole, indexed):
        m.ignite([0, 4])
    for step in range(80):
        water = np.zeros(whole.n, dtype=np.int64)
        water[step % whole.n] = 400 * (step % 3)
        whole.step(water)
        indexed.step(water)
        for a, b in ((whole.energy, indexed.energy), (whole.fuel, indexed.fuel), (whole.air, indexed.air)):
            assert a.tobytes() == b.tobytes()
    assert (whole.fieryness[[1, 2, 3, 5]] > 0).all()  # the fire spread from 0 and 4 to every other building


def test_cooling_building_by_building_gives_the_bits_of_the_array_pass() -> None:
    """`_cool_each` (a few watered buildings) against `_cool_all` on random states: the same energies and
    water, bit for bit, on buildings on fire, merely warm, not inflammable, without fuel, with too little water
    and with plenty."""
    m = model(box_city([Box(i * 20000.0, 0, 5 + i, floors=1 + i % 3, code=i % 3) for i in range(10)]))
    rng = np.random.default_rng(3)
    cases = 0
    for _ in range(400):
        m.reset()
        t = rng.choice([0.0, 10.0, 40.0, 47.0, 200.0, 900.0], size=m.n) * rng.uniform(0.5, 1.5, size=m.n)
        m.energy[:] = np.where(rng.random(m.n) < 0.2, 0.0, t * m.capacity)
        m.fuel[:] = np.where(rng.random(m.n) < 0.2, 0.0, m.initial_fuel * rng.random(m.n))
        m.water[:] = np.where(rng.random(m.n) < 0.3, 0, rng.integers(1, 40000, size=m.n))
        m.inflammable[:] = rng.random(m.n) < 0.8
        idx = np.flatnonzero((m.water > 0) & (m.energy > 0))
        before = (m.energy.copy(), m.water.copy())
        m._cool_all(idx)
        want = (m.energy.copy(), m.water.copy())
        m.energy[:], m.water[:] = before
        m._cool_each(idx.tolist())
        assert m.energy.tobytes() == want[0].tobytes() and np.array_equal(m.water, want[1])
        cases += idx.size
    assert cases > 1000


def test_on_fire_is_codes_1_to_3_for_every_integer_and_any_dtype() -> None:
    from agent.fireview import on_fire

    codes = np.arange(-20, 40)
    want = (codes >= 1) & (codes <= 3)
    for dtype in (np.int64, np.int32, np.int8, np.float64, np.uint8):
        c = codes.astype(dtype) if dtype is not np.uint8 else np.arange(0, 40, dtype=np.uint8)
        w = want if dtype is not np.uint8 else (c >= 1) & (c <= 3)
        got = on_fire(c)
        assert got.dtype == bool and np.array_equal(got, w), dtype
    assert on_fire(np.array([[0, 2], [3, 9]])).tolist() == [[False, True], [True, False]]
    assert bool(on_fire(np.int64(2))) and not bool(on_fire(np.int64(8)))


def test_the_kernels_noise_stream_is_java_util_randoms_gaussians() -> None:
    """Values printed by `new java.util.Random(seed).nextGaussian()` on OpenJDK 17."""
    from sim_lite.java_random import gaussians

    assert gaussians(1, 5).tolist() == [1.561581040188955, -0.6081826070068602, -1.0912278829447088,
                                        -0.6245401364066232, -1.1182832102556484]
    assert float(gaussians(1023, 1000).sum()) == pytest.approx(10.843174250515212, abs=1e-9)
    assert gaussians(1, 4).tolist() == gaussians(1, 5)[:4].tolist()  # an odd count ends inside a pair


def test_with_the_kernels_noise_every_building_burns_its_kth_step_alike() -> None:
    """The server gives each building its own java.util.Random(random.seed): two identical buildings lit at
    different steps burn through the same noise, step for step, and a second model replays it bit for bit."""
    from sim_lite.java_random import gaussians

    city = box_city([Box(20000.0, 20000.0, 10, 1, 0), Box(150000.0, 150000.0, 10, 1, 0)])
    params = FireParams(ray_seed=1023, kernel_noise_seed=7)
    pre = precompute(city, params, use_cache=False, grid_bounds=(0.0, 0.0, 200000.0, 200000.0))

    def burnt_per_step(rng_seed: int) -> np.ndarray:
        m = FireModel(city, params, rng=np.random.default_rng(rng_seed), precomputed=pre)
        m.ignite([0])
        out = []
        for t in range(12):
            if t == 4:
                m.ignite([1])
            before = m.fuel.copy()
            m.step()
            out.append(before - m.fuel)
        return np.array(out)

    a = burnt_per_step(0)
    assert np.array_equal(a, burnt_per_step(99))  # the episode's own generator plays no part
    # Far apart, the two buildings do not heat each other: B's k-th burn is A's k-th, four steps later.
    np.testing.assert_allclose(a[4:, 1], a[:8, 0], rtol=1e-9)
    # The first burn is f0·(T/1000)·g with T = 70.5 (the ignition) and g the stream's first value.
    f0 = float(FireModel(city, params, rng=np.random.default_rng(0), precomputed=pre).initial_fuel[0])
    g = params.burn_rate_mean + params.burn_rate_sd * gaussians(7, 1)[0]
    assert a[0, 0] == pytest.approx(f0 * 0.0705 * g, rel=1e-9)
    own = FireModel(city, FireParams(ray_seed=1023), rng=np.random.default_rng(0), precomputed=pre)
    own.ignite([0])
    own.step()
    assert own.initial_fuel[0] - own.fuel[0] != pytest.approx(a[0, 0], rel=1e-6)  # its own draw differs
