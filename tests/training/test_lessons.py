"""Lessons are generated deterministically from the seed and have the conditions seed §4.4 lists."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from agent.decision.qtable import QTable
from agent.fireview import FireConfig
from sim_lite.city import BUILDING
from tools import training


def _digest(maps: list[training.LessonMap]) -> list:
    return [(m.index, m.city.building_xy.tobytes(), m.city.floors.tobytes(), m.city.code.tobytes(),
             m.placement) for m in maps]


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5, 6])
def test_lesson_is_deterministic_and_seed_dependent(number):
    spec = training.lesson_spec(number)
    a, b = training.build_lesson(spec, 3), training.build_lesson(spec, 3)
    assert _digest(a) == _digest(b)
    c = training.build_lesson(spec, 4)
    assert _digest(a) != _digest(c)


def test_a_lesson_is_four_maps_with_several_placements_each():
    maps = training.build_lesson(training.lesson_spec(3), 0)
    assert sorted({m.index for m in maps}) == [0, 1, 2, 3]
    assert len(maps) == 16
    # Play order: every map once, then every map again with the next placement.
    assert [m.index for m in maps[:8]] == [0, 1, 2, 3, 0, 1, 2, 3]
    assert len({id(m.city) for m in maps}) == 4


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fire_and_civilian_counts(seed):
    for spec in training.LESSONS:
        for m in training.build_lesson(spec, seed):
            p = m.placement
            lo, hi = spec.fires
            assert lo <= len(p.fires) <= hi
            assert len(set(p.fires)) == len(p.fires)
            clo, chi = spec.civilians
            assert clo <= len(p.civilians) <= chi
            assert not set(p.civilians) & set(p.fires)
            assert (m.city.building_urn[list(p.fires)] == BUILDING).all()
            assert (m.city.code[list(p.fires)] == 0).all()  # wooden: they burn
    assert training.lesson_spec(1).fires == (1, 1)
    assert training.lesson_spec(1).civilians == (0, 0) and training.lesson_spec(2).civilians == (0, 0)
    assert training.lesson_spec(3).civilians == (1, 1)
    assert training.lesson_spec(4).civilians[1] > 1


def test_several_fires_start_at_different_times_in_different_parts():
    for m in training.build_lesson(training.lesson_spec(2), 0):
        p = m.placement
        steps = [d for d, _ in p.ignite_at]
        assert steps[0] == 0 and len(p.fires) >= 2
        assert len(steps) >= 2, "several fires must ignite at different steps (different fieriness)"
        assert p.hold_until > max(steps)
        xy = m.city.building_xy[list(p.fires)]
        d = np.linalg.norm(xy[:, None] - xy[None], axis=2)[np.triu_indices(len(xy), 1)]
        extent = np.ptp(m.city.building_xy, axis=0).max()
        assert d.min() > 0.3 * extent, "fires should start in different parts of the city"


def test_civilian_placed_next_to_a_fire():
    for m in training.build_lesson(training.lesson_spec(3), 0):
        xy = m.city.building_xy
        civ = xy[m.placement.civilians[0]]
        nearest_fire = min(np.linalg.norm(xy[f] - civ) for f in m.placement.fires)
        assert nearest_fire < 60000.0  # within a few lots


def test_distance_and_tank_limits_come_in_lessons_5_and_6():
    kernel = FireConfig()
    for spec in training.LESSONS:
        cfg = spec.fire_config()
        if spec.number < 5:
            assert cfg.max_distance >= training.UNLIMITED
        else:
            assert cfg.max_distance == kernel.max_distance
        if spec.number < 6:
            assert cfg.tank_maximum >= training.UNLIMITED
        else:
            assert cfg.tank_maximum == kernel.tank_maximum
        assert cfg.max_water_per_step == kernel.max_water_per_step


def test_staged_ignition_lights_the_late_fires():
    m = training.build_lesson(training.lesson_spec(2), 0)[0]
    late = [(d, b) for d, bs in m.placement.ignite_at if d > 0 for b in bs]
    seen = {}

    class Watch:
        name = "watch"

        def choose(self, view, me):
            for _, b in late:
                seen.setdefault(b, None)
                if view.fieryness[b] in (1, 2, 3) and seen[b] is None:
                    seen[b] = view.time
            return None

    training.play_episode(m, Watch(), 1)
    assert late and all(t is not None and t >= d for (d, b), t in zip(late, (seen[b] for _, b in late), strict=True))


@pytest.mark.parametrize("text,expected", [("1-6", [1, 2, 3, 4, 5, 6]), ("3", [3]), ("1,3-4", [1, 3, 4])])
def test_parse_lessons(text, expected):
    assert training.parse_lessons(text) == expected


@pytest.mark.parametrize("text", ["0", "7", "a-b", "5-2", ""])
def test_parse_lessons_rejects(text):
    with pytest.raises(ValueError):
        training.parse_lessons(text)


def test_paper_like_placement_puts_fires_near_the_civilian_and_one_far():
    spec = training.LessonSpec(3, "paper-like", (2, 3), 12, (1, 1), 1, False, False, 150, paper_share=1.0)
    rng = np.random.default_rng(5)
    city = training.build_lesson_map(spec, 1, rng)[0].city
    for _ in range(5):
        p = training.draw_placement(spec, city, rng)
        assert p.hold_until == 0 and len(p.ignite_at) == 1 and p.ignite_at[0][0] == 0  # all lit at once
        xy = city.building_xy
        d = np.sort(np.linalg.norm(xy[list(p.fires)] - xy[p.civilians[0]], axis=1))
        assert 3 <= len(p.fires) <= 4 and p.civilians[0] not in p.fires
        assert d[-1] > 2 * d[-2]  # one fire far away, the others next to the civilian


def test_big_fire_placements_start_late_and_some_have_no_civilian_near_a_fire():
    base = training.lesson_spec(5)
    spec = replace(base, big_fire_share=1.0, big_preburn=(30, 40))
    rng = np.random.default_rng(11)
    city = training.build_lesson_map(base, 2, rng)[0].city
    placements = [training.draw_placement(spec, city, rng) for _ in range(12)]
    assert all(30 <= p.hold_until <= 40 for p in placements)
    xy = city.building_xy

    def civilian_next_to_a_fire(p) -> bool:  # in one of the 4 buildings nearest a fire (as `training.near`)
        closest = {int(b) for f in p.fires for b in np.argsort(np.linalg.norm(xy - xy[f], axis=1))[1:5]}
        return bool(closest & set(p.civilians))

    near = [civilian_next_to_a_fire(p) for p in placements]
    assert any(near) and not all(near)
    plain = training.draw_placement(base, city, np.random.default_rng(11))
    assert plain.hold_until < 30  # share 0 (the shipped lessons): the usual short pre-burn


def test_lesson_episodes_bound_the_lesson_whatever_the_convergence_rule():
    spec = replace(training.lesson_spec(3), episodes=(5, 5))
    maps = training.build_lesson(spec, 0)[:2]
    converges_at_once = training.Convergence(window=1, patience=1, band=10.0, max_episodes=100)
    res = training.train_on_maps(QTable.zeros(), maps, spec, training.Hyperparameters(), converges_at_once,
                                 np.random.default_rng(0), epsilon=1.0)
    assert len(res.episodes) == 5 and res.converged_at == 2


def test_a_lesson_fire_scheduled_for_step_1_is_lit():
    """Staged ignitions are the env's (`FireEnv(ignite_at=...)`), so a fire due before step 1 burns too (the
    old per-step callback only ever lit fires due at step 2 and later), and the shared city is left alone."""
    spec = training.lesson_spec(2)
    m = training.build_lesson(spec, 0)[0]
    first = m.placement.ignite_at[0][1][0]
    other = next(b for b in range(m.city.n_buildings) if b != first and m.city.code[b] == 0
                 and np.hypot(*(m.city.building_xy[b] - m.city.building_xy[first])) > 60000)
    staged = replace(m.placement, ignite_at=((0, (first,)), (1, (other,))), hold_until=8)
    before = m.city.scenario
    lm = training.LessonMap(spec, m.index, m.city, staged)
    env = lm.env()
    env.reset(seed=0)
    env.step([None] * env.n_brigades)
    assert env.last_view.fieryness[other] > 0  # lit before step 1, burning after it
    assert m.city.scenario is before  # the env got the placement; the city was not changed


def test_held_brigades_rest_until_hold_until_then_play():
    """Before `hold_until` the brigades neither act nor learn: the tactics send rests (no patrol, no refill),
    and from the held step on the strategy plays."""
    from agent.decision.strategies import make_strategy

    spec = training.lesson_spec(2)
    m = training.build_lesson(spec, 0)[0]
    hold = 8
    lm = training.LessonMap(spec, m.index, m.city, replace(m.placement, hold_until=hold))
    env = lm.env()
    view, _ = env.reset(seed=0)
    team = env.team(training.HeldStrategy(make_strategy("adf"), hold))
    start = view.brigade_xy.copy()
    kinds = []
    for _ in range(hold + 3):
        commands = team.commands(view, env.brigade_areas())
        kinds.append({type(c).__name__ for c in commands if c is not None})
        view, *_ = env.step(commands)
        if view.time < hold:
            assert (view.brigade_xy == start).all()
    assert all(k <= {"Rest"} for k in kinds[:hold - 1])  # commands of steps 1 .. hold - 1
    assert any(k - {"Rest"} for k in kinds[hold - 1:])  # then they move or fight
