"""Line-of-sight perception (sim_lite.perception) on geometry we can reason about, on the recorded kernel runs,
and the team beliefs the env hands the decision module."""

from __future__ import annotations

import numpy as np
import pytest
from env_cities import line_city, rect

from agent.world import NEVER_SEEN
from protocol.messages import KASense, decode_message
from protocol.trace import iter_trace
from protocol.urn import PropertyURN as P
from sim_lite.city import BUILDING, ROAD, City, Scenario
from sim_lite.env import FireEnv
from sim_lite.perception import (
    LineOfSight,
    PerceptionConfig,
    TeamBelief,
    building_doors,
    read_perception_config,
    round_to_precision,
)

ROAD_ID = 900


def boxes_city(boxes: list[tuple[float, float, float, float]], doors: list[tuple[int, ...]] | None = None) -> City:
    """Rectangular buildings (ids 1, 2, …; edges 0 bottom, 1 right, 2 top, 3 left) on open ground around one
    road at the origin; `doors[i]` lists building i's edges that open onto the road."""
    n = len(boxes)
    doors = doors or [()] * n
    across = []
    for d in doors:
        a = np.zeros(4, dtype=np.int64)
        a[list(d)] = ROAD_ID
        across.append(a)
    rings = [rect(*b) for b in boxes]
    ids = np.arange(1, n + 1, dtype=np.int64)
    nb = {ROAD_ID: tuple(int(i) for i, d in zip(ids, doors, strict=True) if d)}
    nb.update({int(i): (ROAD_ID,) if d else () for i, d in zip(ids, doors, strict=True)})
    return City(
        name="boxes", building_ids=ids, building_urn=np.full(n, BUILDING, dtype=np.int64), building_apexes=rings,
        building_xy=np.array([r.mean(axis=0) for r in rings]), ground_area=np.full(n, 100, dtype=np.int64),
        floors=np.ones(n, dtype=np.int64), code=np.zeros(n, dtype=np.int64), importance=np.ones(n, dtype=np.int64),
        road_ids=np.array([ROAD_ID]), road_urn=np.array([ROAD]), road_apexes=[rect(-1000, -1000, 1000, 1000)],
        road_xy=np.zeros((1, 2)), area_neighbours=nb, scenario=Scenario(), building_edge_neighbours=across,
    )


# Seen from the origin: a 10 m box in front (1), a narrower one right behind it (2), one off to the side (3),
# one out of range (4), one whose near wall is in range though its centre is not (5).
FRONT, BEHIND, SIDE, FAR, EDGE = (5000, -5000, 15000, 5000), (20000, -2000, 25000, 2000), \
    (-5000, 15000, 5000, 20000), (-45000, -5000, -40000, 5000), (-5000, -36000, 5000, -29000)
BOXES = [FRONT, BEHIND, SIDE, FAR, EDGE]


def seen(city: City, x: float, y: float, config: PerceptionConfig | None = None) -> set[int]:
    los = LineOfSight(city, config, use_disk_cache=False)
    return set(city.building_ids[los.buildings_seen(x, y)].tolist())


def test_a_wall_blocks_and_range_cuts_off() -> None:
    city = boxes_city(BOXES)
    assert seen(city, 0, 0) == {1, 3, 5}  # 2 hides behind 1's walls, 4 lies beyond 30 m
    assert seen(city, 0, 0, PerceptionConfig(max_distance=60000)) == {1, 3, 4, 5}
    assert seen(city, 0, 0, PerceptionConfig(max_distance=28000)) == {1, 3}  # 5's near wall is 29 m away


def test_doors_let_sight_through_a_building() -> None:
    city = boxes_city(BOXES, doors=[(1, 3), (), (), (), ()])  # box 1 open on both sides facing x
    assert seen(city, 0, 0) == {1, 2, 3, 5}


def test_a_brigade_inside_a_building_sees_it_and_only_through_its_doors() -> None:
    closed = boxes_city(BOXES)
    assert seen(closed, 10000, 0) == {1}
    open_east = boxes_city(BOXES, doors=[(1,), (), (), (), ()])
    assert seen(open_east, 10000, 0) == {1, 2}


def test_a_thin_building_between_two_rays_is_missed_as_the_kernel_misses_it() -> None:
    # 72 rays are 5° apart: at 20 m a 0.4 m wide building at 2.5° from the +y axis falls between rays 0 and 1.
    x = 20000 * np.sin(np.radians(2.5))
    city = boxes_city([(x - 200, 19800, x + 200, 20200)])
    assert seen(city, 0, 0) == set()
    assert seen(city, 0, 0, PerceptionConfig(ray_count=720)) == {1}
    on_axis = boxes_city([(-200, 19800, 200, 20200)])  # ray 0 points along +y
    assert seen(on_axis, 0, 0) == {1}


def test_humans_are_seen_in_the_square_unless_a_wall_is_in_between() -> None:
    city = boxes_city(BOXES)
    los = LineOfSight(city, use_disk_cache=False)
    hx = np.array([-29000.0, 31000.0, 22500.0, 10000.0, 0.0])
    hy = np.array([-29000.0, 0.0, 0.0, 0.0, 12000.0])
    # (−29, −29) m is 41 m away but inside the square; 31 m along x is outside; inside box 2 and box 1: walls.
    assert los.humans_seen(0, 0, hx, hy).tolist() == [True, False, False, False, True]
    assert los.humans_seen(10000, 0, hx, hy)[3]  # from inside box 1, its occupant is visible
    doors = boxes_city(BOXES, doors=[(1, 3), (3,), (), (), ()])
    assert LineOfSight(doors, use_disk_cache=False).humans_seen(0, 0, hx, hy)[2]  # through both doorways


def test_doors_are_inferred_facing_the_neighbour_when_the_city_has_no_edge_data() -> None:
    city = line_city(building_at=(0, 2))  # building above road k, linked to road k only
    doors = building_doors(city)
    assert [d.tolist() for d in doors] == [[True, False, False, False]] * 2  # the bottom edge faces the road


def test_perception_config_from_the_map_and_the_kernel_defaults(tmp_path, maps_dir) -> None:
    assert read_perception_config(maps_dir / "test") == PerceptionConfig(30000, 72, 1000, 50)
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "perception.cfg").write_text("perception.los.ray-count: 36\n")
    assert read_perception_config(tmp_path) == PerceptionConfig(30000, 36, 1000, 100)  # code defaults
    (tmp_path / "config" / "perception.cfg").write_text("perception.los.max-distance: far\n")
    with pytest.raises(ValueError, match="perception.los.max-distance='far' is not an integer"):
        read_perception_config(tmp_path)


def test_rounding_is_the_kernels_half_up() -> None:
    v = np.array([0, 499, 500, 1499, 1500, 9999, 10000])
    assert round_to_precision(v, 1000).tolist() == [0, 0, 1000, 1000, 2000, 10000, 10000]
    assert round_to_precision(np.array([24, 25, 74, 75]), 50).tolist() == [0, 50, 50, 100]
    assert round_to_precision(v, 1).tolist() == v.tolist()


def test_rounding_to_an_even_or_odd_precision_is_the_same_half_up_rule() -> None:
    v = np.arange(-3000, 12001)
    for p in (2, 3, 7, 50, 100, 999, 1000):
        rem = v % p
        assert np.array_equal(round_to_precision(v, p), v - rem + np.where(rem >= p // 2, p, 0)), p


# ---- the recorded kernel runs ---------------------------------------------------------------------------


def senses(path):
    """(time, own X, Y, {other entity id: its defined properties}) per KASense of a trace."""
    for frame in iter_trace(path):
        msg = decode_message(frame.data[4:])
        if not isinstance(msg, KASense):
            continue
        own, other = None, {}
        for ch in msg.updates.changes:
            props = {p.urn: p.value for p in ch.properties if p.defined}
            if ch.id == msg.agent_id:
                own = props
            else:
                other[ch.id] = props
        if own is not None and P.X in own:
            yield msg.time, own[P.X], own[P.Y], other


@pytest.fixture(scope="module")
def test_city(maps_dir):
    from sim_lite.gml import load_map

    return load_map(maps_dir / "test")


@pytest.mark.parametrize("trace", ["test-firebrigade-1", "testfire-firebrigade-1", "test-policeforce-1"])
def test_buildings_seen_match_the_kernel_frame_by_frame(trace, traces_dir, maps_dir, test_city) -> None:
    """Every KASense of an agent walking the test map: the buildings it was told about are exactly the ones
    our rays see from where it stood (the sense carries the agent's own X, Y)."""
    los = LineOfSight(test_city, read_perception_config(maps_dir / "test"), use_disk_cache=False)
    buildings = set(test_city.building_ids.tolist())
    frames = differ = 0
    places = set()
    for _, x, y, other in senses(traces_dir / f"{trace}.jsonl.gz"):
        kernel = {b for b, props in other.items() if b in buildings and P.FIERYNESS in props}
        ours = set(test_city.building_ids[los.buildings_seen(x, y)].tolist())
        frames += 1
        differ += kernel != ours
        places.add((x, y))
    assert frames == 300 and len(places) >= 5  # it walked: several viewpoints
    assert differ == 0


def test_civilians_seen_match_the_kernel(traces_dir, maps_dir, test_city) -> None:
    """The police force's senses against the civilians' own positions at the same step (their traces)."""
    where: dict[int, dict[int, tuple[int, int, int, int]]] = {}
    for k in range(1, 6):
        for frame in iter_trace(traces_dir / f"test-civilian-{k}.jsonl.gz"):
            msg = decode_message(frame.data[4:])
            if isinstance(msg, KASense):
                own = next(ch for ch in msg.updates.changes if ch.id == msg.agent_id)
                pr = {p.urn: p.value for p in own.properties if p.defined}
                where.setdefault(msg.agent_id, {})[msg.time] = (pr[P.X], pr[P.Y], pr[P.HP], pr[P.DAMAGE])
    ids = sorted(where)
    cfg = read_perception_config(maps_dir / "test")
    los = LineOfSight(test_city, cfg, use_disk_cache=False)
    sightings = differ = 0
    for t, x, y, other in senses(traces_dir / "test-policeforce-1.jsonl.gz"):
        state = np.array([where[c][t] for c in ids], dtype=np.int64)
        mask = los.humans_seen(x, y, state[:, 0], state[:, 1])
        kernel = {c for c in ids if c in other}
        differ += {c for c, m in zip(ids, mask, strict=True) if m} != kernel
        for c in kernel:
            k = ids.index(c)
            sightings += 1
            assert other[c][P.HP] == round_to_precision(state[k, 2:3], cfg.hp_precision)[0]
            assert other[c][P.DAMAGE] == round_to_precision(state[k, 3:4], cfg.damage_precision)[0]
    assert differ == 0 and sightings >= 10


# ---- team beliefs in the env ----------------------------------------------------------------------------


def test_team_belief_keeps_the_last_sighting_and_its_age() -> None:
    bel = TeamBelief(3, np.array([7, 8]), PerceptionConfig())
    fier = np.array([1, 2, 3])
    temp = np.array([55.9, 60.0, 70.0])
    bel.observe(4, np.array([0, 2]), fier, temp, np.array([1]), np.zeros((2, 2)), np.array([-1, 2]),
                np.array([10000, 8499]), np.array([0, 26]))
    bel.observe(5, np.array([2]), np.array([8, 8, 8]), temp, np.zeros(0, dtype=np.int64), np.zeros((2, 2)),
                np.array([-1, 2]), np.array([10000, 100]), np.array([0, 0]))
    assert bel.fieryness.tolist() == [1, 0, 8] and bel.temperature.tolist() == [55.0, 0.0, 70.0]
    assert bel.last_seen.tolist() == [4, NEVER_SEEN, 5]
    assert bel.civ_known.tolist() == [False, True]
    assert bel.civ_hp[1] == 8000 and bel.civ_damage[1] == 50 and bel.civ_building[1] == 2


def test_env_view_holds_what_the_team_saw() -> None:
    # Brigade on road 0 at (5, 5) m; buildings above roads 0 and 2 are within 30 m, 5 and 11 are not.
    city = line_city(building_at=(0, 2, 5, 11), brigades_at=(0,), civilians_in=(0, 11))
    city.scenario = Scenario(fires=(6, 12), fire_brigades=(100,), civilians=(1, 12))
    env = FireEnv(city, n_brigades=1, steps=5)
    view, _ = env.reset(seed=1)
    truth = env.fire.fieryness
    assert truth[2] > 0 and truth[3] > 0  # both fires burn (buildings 6 and 12)
    assert view.fieryness[2] == 0 and view.fieryness[3] == 0  # … out of sight
    assert view.last_seen.tolist() == [0, 0, NEVER_SEEN, NEVER_SEEN]
    assert view.civilian_ids.tolist() == [env.civilian_ids[0]]  # only the civilian in building 1 … through a door
    view, *_ = env.step([None])
    assert view.last_seen.tolist() == [1, 1, NEVER_SEEN, NEVER_SEEN]
    assert view.temperature.dtype == np.float64 and (view.temperature == np.trunc(view.temperature)).all()

    omni = FireEnv(city, n_brigades=1, steps=5, perception="omniscient")
    full, _ = omni.reset(seed=1)
    assert full.last_seen is None and full.fieryness[2] > 0 and len(full.civilian_ids) == 2
    with pytest.raises(ValueError, match="unknown perception 'xray'"):
        FireEnv(city, perception="xray")


def test_los_episodes_are_reproducible(test_city) -> None:
    import dataclasses

    from agent.decision.strategies import make_strategy
    from sim_lite.env import run_episode

    city = dataclasses.replace(test_city, scenario=dataclasses.replace(test_city.scenario, fires=(953, 940)))
    runs = [run_episode(FireEnv(city, n_brigades=2, steps=60), make_strategy("adf"), seed=3, history=True)
            for _ in range(2)]
    assert runs[0].history == runs[1].history
    assert runs[0].extinguish_accepted > 0  # the brigades found the fires by sight and fought them


def test_per_area_sight_comes_back_from_the_disk_cache(monkeypatch, tmp_path, test_city) -> None:
    import sim_lite.perception as perception

    monkeypatch.setenv("FIREBRIGADE_CACHE", str(tmp_path))
    monkeypatch.setattr(perception, "DISK_CACHE_MIN_AREAS", 1)
    fresh = LineOfSight(test_city)  # casts from every area centre and stores the result
    assert len(list(tmp_path.glob("los-*.npz"))) == 1
    monkeypatch.setattr(perception.LineOfSight, "_cast", lambda *a: pytest.fail("cast despite the cache"))
    cached = LineOfSight(test_city)
    for x, y in np.concatenate([test_city.building_xy, test_city.road_xy]).tolist():
        assert cached.buildings_seen(x, y).tolist() == fresh.buildings_seen(x, y).tolist()


def test_from_inside_refuge_960_only_it_and_251_are_seen(test_city) -> None:
    """Live runs' game logs show a brigade refilling in refuge 960 never sees more than {960, 251}: its walls
    block the view but for its door (research note of 2026-12-17)."""
    los = LineOfSight(test_city, use_disk_cache=False)
    x, y = test_city.building_xy[test_city.building_index(960)]
    assert set(test_city.building_ids[los.buildings_seen(x, y)].tolist()) == {960, 251}


def _cast_by_crossings(los: LineOfSight, x: float, y: float) -> np.ndarray:
    """The cast computed from `_crossings` alone, ray by edge, as before the tables: the reference."""
    from sim_lite.perception import _crossings

    idx = los._near(x, y)
    if idx.size == 0:
        return np.zeros(0, dtype=np.int64)
    t, hit = _crossings(x, y, los._ray_dx, los._ray_dy, los.edges, idx, los._ray_len)
    stop = np.where(hit & los.edges.wall[idx][None, :], t, np.inf).min(axis=1)
    return np.unique(los.edges.owner[idx[(hit & (t <= stop[:, None])).any(axis=0)]])


def test_the_tabled_cast_sees_what_crossings_see_everywhere(maps_dir, test_city) -> None:
    """Random points over the map and its surroundings, every edge's ends and middle (rays that start on a
    wall), every area centre: the same buildings as the reference."""
    los = LineOfSight(test_city, read_perception_config(maps_dir / "test"), use_disk_cache=False)
    e = los.edges
    lo, hi = los._area_xy.min(axis=0) - 5000, los._area_xy.max(axis=0) + 5000
    points = [tuple(p) for p in np.random.default_rng(7).uniform(lo, hi, size=(3000, 2))]
    ends = np.stack([e.x1, e.y1], axis=1)
    middles = np.stack([(e.x1 + e.x2) / 2, (e.y1 + e.y2) / 2], axis=1)
    points += [tuple(p) for p in np.concatenate([ends, middles]).tolist()]
    points += [tuple(p) for p in los._area_xy.tolist()]
    seen_somewhere = 0
    for x, y in points:
        got = los._cast(x, y)
        assert np.array_equal(got, _cast_by_crossings(los, x, y)), (x, y)
        seen_somewhere += got.size > 0
    assert seen_somewhere > len(points) // 2
