"""SIMULATION.md §7 acceptance data (G1–G5) and the §1.9 variants, reproduced by sim_lite's fire model.

§7 was measured on the server's fire core with one random draw (seed 1023). Its tolerance: ±20 % on timings,
plus the ray-noise spread. We therefore
- run the isolated and paired buildings in the same 200 m air grid, checking first-appearance steps with
  ±20 % (+1 step for rounding) and temperatures with ±10 %;
- check sampled radiation weights against the spec within the binomial spread of the ray sampling, and the
  pair dynamics with the spec's weight injected (so the ray noise does not hide a dynamics error);
- check the real maps (G4, G5) as distributions over several seeds: the spec's single run must fall inside
  a window around our seed mean, ±(2 sample sd + 20 %), which does not widen as seeds are added.

Where sim_lite differs from the spec, the test says so with an explicit known-deviation mark (a strict xfail
naming the difference; the README's fidelity section lists them), rather than a looser assertion.
"""

from __future__ import annotations

import numpy as np
import pytest
from fire_cities import facing_wall_weight, isolated, pair, world_model

from sim_lite.fire import FireModel, FireParams, precompute
from sim_lite.gml import load_map

ON_FIRE = (1, 2, 3)
EXTINGUISHED = (5, 6, 7)


def timing_ok(got: int | None, want: int | tuple[int, int]) -> bool:
    """±20 % (+1 step for rounding) of the server's step, or of a range the spec gives ("t ≈ 50–61")."""
    lo, hi = want if isinstance(want, tuple) else (want, want)
    return got is not None and lo - 0.2 * lo - 1 <= got <= hi + 0.2 * hi + 1


def known_deviation(reason: str):
    """sim_lite differs from the spec here (README, fidelity): the spec's assertion is kept and must fail."""
    return pytest.mark.xfail(strict=True, reason=f"known deviation: {reason}")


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
G2_DEVIATIONS = {  # (side, floors, gap): how sim_lite differs (README, fidelity)
    (20, 1, 3): "B peaks at 46.9° and crosses the 47° ignition point at step 30; the server's B peaked at 46° "
                "and never ignited (a knife edge: the approach itself matches, see the peak test)",
}
G2_PARAMS = [pytest.param(*c, id=f"{c[0]}m-{c[1]}fl-gap{c[2]}",
                          marks=[known_deviation(G2_DEVIATIONS[c[:3]])] if c[:3] in G2_DEVIATIONS else [])
             for c in G2_CASES]


def _rays(side_m: float) -> int:
    return 4 * int(np.ceil(side_m * 1000 * 0.0025))


@pytest.mark.parametrize("side", [10, 20])
@pytest.mark.parametrize("gap", GAPS)
def test_g2_sampled_weights(side, gap):
    """w_A→B drawn by ray sampling: exactly 1/4 for a shared wall; otherwise the seed mean matches the
    geometric expectation and the spec's single draw lies within the binomial spread of ours."""
    weights = [world_model(pair(side, 1, gap), seed).pre.weight_matrix(2)[0, 1] for seed in range(WEIGHT_SEEDS)]
    assert weight_problems(weights, side, gap) == []


WEIGHT_SEEDS = 6


def weight_problems(weights: list[float], side: int, gap: int) -> list[str]:
    """What is wrong with sampled weights w_A→B: a shared wall gives exactly 1/4; otherwise the seed mean must
    match the geometric expectation within 3 standard errors of the mean (+0.005 for the geometry's
    approximation), and the spec's single server draw must lie within 3 sd of one draw of that expectation."""
    if gap == 0:
        return [] if weights == pytest.approx([0.25] * len(weights)) else [f"shared wall: {weights}, want 0.25"]
    expected = facing_wall_weight(side, gap)
    sd = np.sqrt(expected * (1 - expected) / _rays(side))  # one draw of the ray sampling
    out = []
    if abs(np.mean(weights) - expected) > 3 * sd / np.sqrt(len(weights)) + 0.005:
        out.append(f"mean {np.mean(weights):.4f} vs expected {expected:.4f}")
    spec = G2[(side, 1)][GAPS.index(gap)][0]
    if abs(spec - expected) > 3 * sd:
        out.append(f"spec's draw {spec} is not a draw of {expected:.4f}")
    return out


@pytest.mark.parametrize("side", [10, 20])
@pytest.mark.parametrize("gap", GAPS)
def test_the_weight_check_fails_at_weight_zero_and_at_double(side, gap):
    """The check above must be able to fail: no radiation (w = 0) or twice the radiation is caught."""
    assert weight_problems([0.0] * WEIGHT_SEEDS, side, gap)
    expected = 0.25 if gap == 0 else facing_wall_weight(side, gap)
    assert weight_problems([2 * expected] * WEIGHT_SEEDS, side, gap)


def _pair_run(side: int, floors: int, gap: int, w: float) -> tuple[int | None, float]:
    """(step B ignites or None within 200 steps, B's peak temperature before that) with w_A→B = w_B→A = w."""
    m = world_model(pair(side, floors, gap), 0, weights=np.array([[0.0, w], [w, 0.0]]))
    m.ignite([0])
    lit, peak_before = None, 0.0
    for t in range(1, 201):
        m.step()
        if m.fieryness[1] in ON_FIRE:
            lit = t
            break
        peak_before = max(peak_before, float(m.temperature[1]))
    return lit, peak_before


@pytest.mark.parametrize("side,floors,gap,w,ignite_step,peak", G2_PARAMS)
def test_g2_spread_between_two_buildings(side, floors, gap, w, ignite_step, peak):
    """With the spec's w_A→B (= w_B→A) injected, B ignites when the server's B did, or — where the spec says
    "never" — never."""
    lit, _ = _pair_run(side, floors, gap, w)
    if ignite_step is not None:
        assert timing_ok(lit, ignite_step), f"B ignited at {lit}, server {ignite_step}"
    else:
        assert lit is None, f"B ignited at {lit}, the server's never did"


G2_PEAKS = [c for c in G2_CASES if c[5] is not None]


@pytest.mark.parametrize("side,floors,gap,w,ignite_step,peak", G2_PEAKS,
                         ids=[f"{s}m-{f}fl-gap{g}" for s, f, g, *_ in G2_PEAKS])
def test_g2_b_approaches_the_ignition_point_as_the_servers_did(side, floors, gap, w, ignite_step, peak):
    """Where the server's B peaked a few degrees below the ignition point (47°), ours peaks within 5 %."""
    _, peak_before = _pair_run(side, floors, gap, w)
    assert peak_before == pytest.approx(peak, rel=0.05)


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
    (20, 1, 1, 1000, (50, 61), 0.1),  # "W = 1000: t ≈ 50–61 (fuel left ≈ 0.1)"; the spec gives no k: from the start
    (20, 1, 1, 3000, 1, None),
    (20, 1, 5, 3000, 11, 0.82),
    (20, 1, 10, 3000, 27, 0.40),
    (20, 1, 20, 3000, 32, 0.21),
    (20, 3, 1, 3000, None, None),
    (20, 3, 1, 6000, 3, None),
    (20, 3, 10, 12000, 31, 0.13),
    (20, 3, 10, 24000, 18, 0.42),
]


G3_FUEL_DEVIATIONS = {  # (side, floors, k, W): how sim_lite differs (README, fidelity)
    (20, 1, 1, 1000): "at W = 1000 the fire is put out as late as the server's (step 62–67 vs 50–61) but "
                      "with 0.17–0.29 of its fuel left instead of ≈ 0.1",
}


def _g3_outcome(side: int, floors: int, k: int, water: int) -> tuple[int | None, float]:
    """Median over 3 seeds of (first step at code 5–7 or None, fuel fraction left then)."""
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
    return sorted(outcomes, key=lambda o: (o[0] is None, o[0]))[1]


@pytest.mark.parametrize("case", G3, ids=[f"{s}m-{f}fl-k{k}-W{w}" for s, f, k, w, *_ in G3])
def test_g3_water_on_isolated_building(case):
    side, floors, k, water, want_t, _ = case
    t, _fuel = _g3_outcome(side, floors, k, water)
    if want_t is None:
        assert t is None, f"extinguished at {t}, the server never managed"
    else:
        assert timing_ok(t, want_t), f"extinguished at {t}, server {want_t}"


G3_FUEL = [pytest.param(*c, id=f"{c[0]}m-{c[1]}fl-k{c[2]}-W{c[3]}",
                        marks=[known_deviation(G3_FUEL_DEVIATIONS[c[:4]])] if c[:4] in G3_FUEL_DEVIATIONS else [])
           for c in G3 if c[5] is not None]


@pytest.mark.parametrize("side,floors,k,water,want_t,want_fuel", G3_FUEL)
def test_g3_fuel_left_when_put_out(side, floors, k, water, want_t, want_fuel):
    """The fuel fraction left when the fire is put out, within 0.06 of the server's."""
    _t, fuel = _g3_outcome(side, floors, k, water)
    assert fuel == pytest.approx(want_fuel, abs=0.06)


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


def spread_window(ours: list[int]) -> tuple[float, float]:
    """Our seed mean ± (2 sample sd + max(2, 20 %)): the mean and the sd settle as seeds are added, so the window
    does not widen with the seed count (a min–max range would)."""
    m = float(np.mean(ours))
    s = float(np.std(ours, ddof=1)) if len(ours) > 1 else 0.0
    band = 2.0 * s + max(2.0, 0.2 * m)
    return m - band, m + band


def within_spread(spec: int, ours: list[int]) -> bool:
    """The server's single run lies within our `spread_window`."""
    lo, hi = spread_window(ours)
    return lo <= spec <= hi


def test_the_map_window_does_not_widen_with_more_seeds():
    draws = np.random.default_rng(0).poisson(20, 4000).tolist()
    widths = {n: np.subtract(*spread_window(draws[:n])[::-1]) for n in (8, 64, 4000)}
    ranges = {n: max(draws[:n]) - min(draws[:n]) for n in (8, 64, 4000)}
    assert max(widths.values()) <= 1.4 * min(widths.values()), widths
    assert ranges[4000] >= 1.5 * ranges[8], ranges  # what a min-max window would have done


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
