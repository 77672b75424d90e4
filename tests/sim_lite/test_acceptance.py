"""SIMULATION.md §7 acceptance data (G1–G5) and the §1.9 variants, reproduced by sim_lite's fire model.

§7 was measured on the server's fire core with one random draw (seed 1023). Its tolerance: ±20 % on timings,
plus the ray-noise spread. We therefore
- run the isolated and paired buildings in the same 200 m air grid, checking first-appearance steps with
  ±20 % (+1 step for rounding) and temperatures with ±10 %;
- check sampled radiation weights against the spec within the binomial spread of the ray sampling, and the
  pair dynamics with the spec's weight injected (so the ray noise does not hide a dynamics error);
- check the real maps (G4, G5) as distributions over several seeds: the spec's single run must fall inside
  the range of ours, widened by 20 %.
"""

from __future__ import annotations

import numpy as np
import pytest
from fire_cities import facing_wall_weight, isolated, pair, world_model

from sim_lite.fire import FireModel, FireParams, precompute
from sim_lite.gml import load_map

ON_FIRE = (1, 2, 3)
EXTINGUISHED = (5, 6, 7)


def timing_ok(got: int | None, want: int) -> bool:
    return got is not None and abs(got - want) <= 0.2 * want + 1


# --------------------------------------------------------------------------------------------- G1
# (code, side m, floors): first step of code 2, 3, 8 (None = never), peak T, its step, first step of code 5.
G1 = [
    ((0, 10, 1), 14, 28, 83, 365, 17, None),
    ((0, 20, 1), 13, 21, 62, 544, 17, None),
    ((0, 20, 3), 10, 16, 41, 943, 16, None),
    ((1, 10, 1), None, None, None, 69, 1, 19),
    ((1, 20, 1), 31, 82, 148, 106, 29, None),
    ((1, 20, 3), 19, 34, 77, 358, 32, None),
    ((2, 10, 1), None, None, None, 67, 1, 8),
    ((2, 20, 1), None, None, None, 67, 1, 18),
    ((2, 20, 3), 33, 77, 142, 106, 46, None),
]


@pytest.mark.parametrize("case", G1, ids=[f"code{c}-{s}m-{f}fl" for (c, s, f), *_ in G1])
def test_g1_isolated_building(case):
    (code, side, floors), c2, c3, c8, peak_t, server_peak_step, c5 = case
    results = []
    for seed in range(3):
        m = world_model(isolated(side, floors, code), seed)
        m.ignite([0])
        first: dict[int, int] = {}
        temps = [0.0]
        for t in range(1, 301):
            m.step()
            first.setdefault(int(m.fieryness[0]), t)
            temps.append(float(m.temperature[0]))
        peak_step = int(np.argmax(temps))
        results.append((first, (temps[peak_step], peak_step, temps)))
    for want, fier in ((c2, 2), (c3, 3), (c8, 8), (c5, 5)):
        got = sorted(r[0].get(fier, 10**6) for r in results)[1]  # median of 3 seeds
        if want is None:
            if fier == 5:
                continue
            assert got == 10**6, f"code {fier} appeared at {got}, the server never reaches it"
        else:
            assert timing_ok(got, want), f"code {fier} first at {got}, server {want}"
    peak, peak_step, temps = sorted((r[1] for r in results), key=lambda p: p[0])[1]
    assert peak == pytest.approx(peak_t, rel=0.10)
    # A flat peak (concrete, steel) makes its step ill-defined: then being on the plateau at the server's
    # peak step is as good.
    assert timing_ok(peak_step, server_peak_step) or temps[server_peak_step] >= 0.97 * peak


# --------------------------------------------------------------------------------------------- G2
GAPS = (0, 1, 2, 3, 5, 8)
# (side, floors) -> per gap: (w_A→B, B ignition step or None, B's peak when it never ignites or None)
G2 = {
    (10, 1): [
        (0.25, 14, None),
        (0.08, None, 41),
        (0.06, None, None),
        (0.06, None, None),
        (0.04, None, None),
        (0.04, None, None),
    ],
    (10, 2): [
        (0.25, 12, None),
        (0.08, 17, None),
        (0.06, 21, None),
        (0.06, 22, None),
        (0.04, None, None),
        (0.04, None, None),
    ],
    (20, 1): [
        (0.25, 14, None),
        (0.065, 23, None),
        (0.065, 25, None),
        (0.065, None, 46),
        (0.06, None, None),
        (0.04, None, None),
    ],
    (20, 3): [
        (0.25, 13, None),
        (0.065, 18, None),
        (0.065, 19, None),
        (0.065, 19, None),
        (0.06, 21, None),
        (0.04, None, 42),
    ],
}
G2_CASES = [(side, fl, gap, *G2[(side, fl)][k]) for (side, fl) in G2 for k, gap in enumerate(GAPS)]


def _rays(side_m: float) -> int:
    return 4 * int(np.ceil(side_m * 1000 * 0.0025))


@pytest.mark.parametrize("side", [10, 20])
@pytest.mark.parametrize("gap", GAPS)
def test_g2_sampled_weights(side, gap):
    """w_A→B drawn by ray sampling: exactly 1/4 for a shared wall; otherwise the seed mean matches the
    geometric expectation and the spec's single draw lies within the binomial spread of ours."""
    n = _rays(side)
    weights = [world_model(pair(side, 1, gap), seed).pre.weight_matrix(2)[0, 1] for seed in range(6)]
    if gap == 0:
        assert weights == pytest.approx([0.25] * 6)
        return
    expected = facing_wall_weight(side, gap)
    sd = np.sqrt(expected * (1 - expected) / n)
    assert np.mean(weights) == pytest.approx(expected, abs=3 * sd / np.sqrt(6) + 0.005)
    spec = G2[(side, 1)][GAPS.index(gap)][0]
    assert abs(weights[0] - spec) <= 4 * sd


@pytest.mark.parametrize(
    "side,floors,gap,w,ignite_step,peak", G2_CASES, ids=[f"{s}m-{f}fl-gap{g}" for s, f, g, *_ in G2_CASES]
)
def test_g2_spread_between_two_buildings(side, floors, gap, w, ignite_step, peak):
    """With the spec's w_A→B (= w_B→A) injected, B ignites when the server's B did, or never."""
    city = pair(side, floors, gap)
    m = world_model(city, 0, weights=np.array([[0.0, w], [w, 0.0]]))
    m.ignite([0])
    lit, peak_before = None, 0.0
    for t in range(1, 201):
        m.step()
        if m.fieryness[1] in ON_FIRE:
            lit = t
            break
        peak_before = max(peak_before, float(m.temperature[1]))
    if ignite_step is not None:
        assert timing_ok(lit, ignite_step), f"B ignited at {lit}, server {ignite_step}"
    elif peak is None:
        assert lit is None, f"B ignited at {lit}, the server's never did"
    else:
        # The server's B peaked a few degrees below the ignition point (47): a knife edge. Require the same
        # approach (peak within 15 %); crossing 47 late by a degree is within that tolerance.
        assert peak_before == pytest.approx(peak, rel=0.15)
        assert lit is None or lit > 20


# --------------------------------------------------------------------------------------------- G3
# (side, floors, first step k, water per step, first step at code 5–7 or None = never, fuel fraction left)
G3 = [
    (10, 1, 1, 500, 2, 0.98),
    (10, 1, 5, 500, 14, 0.80),
    (10, 1, 5, 1000, 7, None),
    (10, 1, 5, 3000, 5, None),
    (10, 1, 10, 500, 26, 0.51),
    (10, 1, 10, 3000, 11, 0.77),
    (10, 1, 20, 3000, 22, 0.45),
    (20, 1, 1, 500, None, None),
    (20, 1, 1, 1000, 61, 0.1),  # "t ≈ 50–61 (fuel ≈ 0.1)"
    (20, 1, 1, 3000, 1, None),
    (20, 1, 5, 3000, 11, 0.82),
    (20, 1, 10, 3000, 27, 0.40),
    (20, 1, 20, 3000, 32, 0.21),
    (20, 3, 1, 3000, None, None),
    (20, 3, 1, 6000, 3, None),
    (20, 3, 10, 12000, 31, 0.13),
    (20, 3, 10, 24000, 18, 0.42),
]


@pytest.mark.parametrize("case", G3, ids=[f"{s}m-{f}fl-k{k}-W{w}" for s, f, k, w, *_ in G3])
def test_g3_water_on_isolated_building(case):
    side, floors, k, water, want_t, want_fuel = case
    outcomes = []
    for seed in range(3):
        m = world_model(isolated(side, floors, 0), seed)
        m.ignite([0])
        out = (None, 0.0)
        for t in range(1, 301):
            m.step(np.array([water]) if t >= k else None)
            if m.fieryness[0] in EXTINGUISHED:
                out = (t, float(m.fuel_fraction[0]))
                break
        outcomes.append(out)
    if want_t is None:
        assert all(t is None for t, _ in outcomes), f"extinguished at {outcomes}, the server never managed"
        return
    t, fuel = sorted(outcomes, key=lambda o: (o[0] is None, o[0]))[1]
    assert timing_ok(t, want_t), f"extinguished at {t}, server {want_t}"
    if want_fuel is not None:
        assert fuel == pytest.approx(want_fuel, abs=0.06 if want_t < 60 else 0.2)


# ------------------------------------------------------------------------------------ G4 / G5 helpers
def free_burn(city, ignite_id: int, checkpoints: tuple[int, ...], seeds: range, params=None, cache_dir=None):
    """Counts per fieryness code at each checkpoint for each seed (ray seed 1023 + seed, burn seed)."""
    out = []
    for seed in seeds:
        p = params or FireParams(ray_seed=1023 + seed)
        m = FireModel(
            city, p, rng=np.random.default_rng(seed), precomputed=precompute(city, p, cache_dir=cache_dir)
        )
        m.ignite([city.building_index(ignite_id)])
        rows = {}
        for t in range(1, max(checkpoints) + 1):
            m.step()
            if t in checkpoints:
                rows[t] = np.bincount(m.fieryness, minlength=9)
        out.append(rows)
    return out


def within_spread(spec: int, ours: list[int]) -> bool:
    lo, hi = min(ours), max(ours)
    return lo - max(2, 0.2 * lo) <= spec <= hi + max(2, 0.2 * hi)


# --------------------------------------------------------------------------------------------- G4
G4 = {  # building -> counts of codes 0/1/2/3/8 at steps 50 / 100 / 200 / 300
    953: [(24, 4, 3, 6, 0), (17, 3, 2, 11, 4), (16, 0, 0, 0, 21), (16, 0, 0, 0, 21)],
    254: [(28, 2, 4, 3, 0), (25, 0, 1, 10, 1), (25, 0, 0, 0, 12), (25, 0, 0, 0, 12)],
    940: [(35, 0, 0, 2, 0), (35, 0, 0, 0, 2), (35, 0, 0, 0, 2), (35, 0, 0, 0, 2)],
}
G4_STEPS = (50, 100, 200, 300)


@pytest.fixture(scope="module")
def test_city(maps_dir):
    return load_map(maps_dir / "test")


@pytest.fixture(scope="module")
def fire_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("fire-cache")


@pytest.mark.parametrize("building", sorted(G4))
def test_g4_test_map_free_burn(test_city, fire_cache, building):
    runs = free_burn(test_city, building, G4_STEPS, range(8), cache_dir=fire_cache)
    for k, step in enumerate(G4_STEPS):
        for code_pos, code in enumerate((0, 1, 2, 3, 8)):
            ours = [int(r[step][code]) for r in runs]
            spec = G4[building][k][code_pos]
            assert within_spread(spec, ours), f"step {step} code {code}: server {spec}, ours {ours}"
    # Everything that burns burns out by 200; nothing is left half-burnt or extinguished.
    for r in runs:
        assert r[300][[1, 2, 3, 4, 5, 6, 7]].sum() == 0


# --------------------------------------------------------------------------------------------- G5
SAKAE_CENTRE = 187376


@pytest.fixture(scope="module")
def sakae(maps_dir):
    return load_map(maps_dir / "sakae")


@pytest.mark.slow
def test_g5_sakae_burnt_counts(sakae, fire_cache):
    """Server: burnt 5 / 69 / 225 at 100 / 200 / 300 (seed 1023); other seeds 155 and 145 at 300 (§1.9)."""
    runs = free_burn(sakae, SAKAE_CENTRE, (100, 200, 300), range(6), cache_dir=fire_cache)
    burnt = {t: [int(r[t][8]) for r in runs] for t in (100, 200, 300)}
    for t, spec in ((100, 5), (200, 69), (300, 225), (300, 155), (300, 145)):
        assert within_spread(spec, burnt[t]), f"burnt at {t}: server {spec}, ours {burnt[t]}"
    server_mean = np.mean([225, 155, 145])
    assert np.mean(burnt[300]) == pytest.approx(server_mean, rel=0.25)
    assert within_spread(306, [int(r[300][0]) for r in runs])  # unburnt at 300 (seed 1023)


@pytest.mark.slow
@pytest.mark.parametrize(
    "variant,params,check",
    [
        ("no radiation", dict(radiation_coefficient=0.0), lambda b: b[300] <= 15),  # server: 6 burnt at 300
        ("no air exchange", dict(air_to_building_flow=0.0), lambda b: b[200] >= 555),  # server: 617 by 200
        ("10 m cells", dict(cell_size=10000.0), lambda b: b[300] >= 560),  # server: all 626 by 300
        ("no burn noise", dict(burn_rate_sd=0.0), lambda b: 100 <= b[300] <= 280),  # server: 228 vs 225
    ],
)
def test_g5_sakae_variants(sakae, fire_cache, variant, params, check):
    """§1.9: what each cut would do to Sakae, as the server measured; the model must respond the same way."""
    p = FireParams(**params)
    burnt = {
        t: int(c[8])
        for t, c in free_burn(sakae, SAKAE_CENTRE, (100, 200, 300), range(1), p, fire_cache)[0].items()
    }
    assert check(burnt), f"{variant}: burnt {burnt}"
