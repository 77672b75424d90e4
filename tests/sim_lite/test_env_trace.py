"""sim_lite's brigades against the recorded kernel runs (protocol/data/traces, test map).

- The walking rate: the longest single-step walk of the rescue agents along their POSITION_HISTORY is the
  traffic simulator's free-path rate, which `MOVE_MM_PER_STEP` (0.7 m/s × 60 s) must match; civilians likewise
  with `CIVILIAN_MM_PER_STEP`.
- The `testfire` run: fires at 905 and 944, the old sample fire brigade in building 256 pouring 3000 per step on
  905 from timestep 2. Replayed in sim_lite with the floors and building codes the kernel's GIS drew for that
  run (read from KA_CONNECT_OK), the same command sequence must give the same tank levels step by step (the
  timestep-2 command dropped by ``ignoreuntil``) and put 905 out within a step of the kernel.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from agent.fireview import MINOR_DAMAGE
from agent.tactics import Extinguish
from protocol.messages import AKExtinguish, KAConnectOK, KASense, decode_message
from protocol.trace import iter_trace
from protocol.urn import PropertyURN as P
from sim_lite.brigades import MOVE_MM_PER_STEP
from sim_lite.civilians import CIVILIAN_MM_PER_STEP
from sim_lite.env import FireEnv


def self_states(path) -> tuple[dict, dict, list]:
    """Per KASense time: the agent's own properties; also KA_CONNECT_OK entities and its extinguish commands."""
    own: dict[int, dict[int, object]] = {}
    entities: dict[int, object] = {}
    extinguish = []
    for frame in iter_trace(path):
        msg = decode_message(frame.data[4:])
        if isinstance(msg, KAConnectOK):
            entities = {e.id: e for e in msg.entities}
        elif isinstance(msg, KASense):
            for ch in msg.updates.changes:
                if ch.id == msg.agent_id:
                    own[msg.time] = {p.urn: p.value for p in ch.properties if p.defined}
        elif isinstance(msg, AKExtinguish):
            extinguish.append(msg)
    return own, entities, extinguish


def longest_step_walk(own: dict) -> float:
    best = 0.0
    for props in own.values():
        hist = props.get(P.POSITION_HISTORY)
        if hist is not None and len(hist) >= 4:
            h = np.asarray(hist, dtype=np.float64).reshape(-1, 2)
            best = max(best, float(np.hypot(*np.diff(h, axis=0).T).sum()))
    return best


def test_rescue_agents_walk_at_most_move_mm_per_step(traces_dir) -> None:
    longest = [longest_step_walk(self_states(traces_dir / f"test-{a}-1.jsonl.gz")[0])
               for a in ("ambulanceteam", "firebrigade")]
    assert max(longest) == pytest.approx(MOVE_MM_PER_STEP, rel=0.03)  # 41.8 m in the ambulance run
    assert all(0.85 * MOVE_MM_PER_STEP <= d <= 1.03 * MOVE_MM_PER_STEP for d in longest)  # brigade: 37.2 m


def test_civilians_walk_at_most_civilian_mm_per_step(traces_dir) -> None:
    longest = [longest_step_walk(self_states(traces_dir / f"test-civilian-{k}.jsonl.gz")[0]) for k in range(1, 6)]
    assert max(longest) == pytest.approx(CIVILIAN_MM_PER_STEP, rel=0.15)


@pytest.fixture(scope="module")
def testfire(traces_dir, maps_dir):
    from sim_lite.fire import FireParams
    from sim_lite.gml import load_map

    own, entities, extinguish = self_states(traces_dir / "testfire-firebrigade-1.jsonl.gz")
    city = load_map(maps_dir / "test")
    floors, code = city.floors.copy(), city.code.copy()
    for bid in city.building_ids.tolist():
        e = entities[bid]
        i = city.building_index(bid)
        floors[i], code[i] = e.value(P.FLOORS), e.value(P.BUILDING_CODE)
        assert e.value(P.BUILDING_AREA_GROUND) == city.ground_area[i]  # same geometry as our loader's
    scen = dataclasses.replace(city.scenario, fires=(905, 944))
    city = dataclasses.replace(city, floors=floors, code=code, scenario=scen)
    return own, extinguish, city, FireParams.from_config(maps_dir / "test" / "config")


def test_testfire_replay_water_and_extinguish_step(testfire) -> None:
    own, extinguish, city, params = testfire
    assert [(c.time, c.target, c.water) for c in extinguish][:2] == [(2, 905, 3000), (3, 905, 3000)]
    # kernel state after step t is what the agent senses at time t + 1
    kernel_water = {t - 1: props[P.WATER_QUANTITY] for t, props in own.items() if P.WATER_QUANTITY in props}
    kernel_out = 7  # 905 shows code 5 from the state after step 7 (sense 8)
    env = FireEnv(city, params=params, early_termination=False, steps=12)
    b905 = city.building_index(905)
    sent = {c.time: Extinguish(c.target, c.water) for c in extinguish}
    out_steps = []
    for seed in range(4):
        view, _ = env.reset(seed=seed)
        assert [int(x) for x in view.brigade_xy[0]] == [own[1][P.X], own[1][P.Y]]  # same start point
        out = None
        for t in range(1, 9):
            # the trace's own extinguish commands, each in the step of its time (those before 3 are dropped)
            view, *_ = env.step([sent.get(t)])
            assert int(view.brigade_water[0]) == kernel_water[t], f"seed {seed}, step {t}"
            if out is None and view.fieryness[b905] == MINOR_DAMAGE:
                out = t
        out_steps.append(out)
    assert all(s is not None and abs(s - kernel_out) <= 1 for s in out_steps), out_steps
