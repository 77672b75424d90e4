"""Hand-made small worlds for the agent tests, built from protocol entities as a kernel would send them."""

from __future__ import annotations

from agent.world import WorldModel
from protocol.entities import Config, Edge, Entity, Property
from protocol.urn import EntityURN as E
from protocol.urn import PropertyURN as P

ROAD = 10000  # mm: roads are 10 m squares along y = 0..10 m
BRIGADE = 900
OTHER_BRIGADE = 901


def config(**overrides: str) -> Config:
    data = {
        "kernel.agents.think-time": "1000", "kernel.agents.ignoreuntil": "3",
        "kernel.startup.connect-time": "300000", "fire.tank.maximum": "15000",
        "fire.tank.refill_rate": "1500", "fire.tank.refill_hydrant_rate": "400",
        "fire.extinguish.max-sum": "3000", "fire.extinguish.max-distance": "15000",
    }
    data.update(overrides)
    return Config(data)


def square(x0: int, y0: int, x1: int, y1: int, bottom=0, right=0, top=0, left=0) -> tuple[Edge, ...]:
    """A square outline, edges anticlockwise from the bottom-left corner, with each side's neighbour."""
    return (Edge(x0, y0, x1, y0, bottom), Edge(x1, y0, x1, y1, right), Edge(x1, y1, x0, y1, top),
            Edge(x0, y1, x0, y0, left))


def area(urn: int, eid: int, x0: int, y0: int, x1: int, y1: int, **sides: int) -> Entity:
    props = [Property.of(P.X, (x0 + x1) // 2), Property.of(P.Y, (y0 + y1) // 2),
             Property.of(P.EDGES, square(x0, y0, x1, y1, **sides))]
    if urn not in (E.ROAD, E.HYDRANT):
        props += [Property.of(P.FLOORS, 1), Property.of(P.BUILDING_CODE, 0),
                  Property.of(P.BUILDING_AREA_GROUND, 100), Property.of(P.BUILDING_AREA_TOTAL, 100),
                  Property.of(P.IMPORTANCE, 1)]
    return Entity(urn, eid, tuple(props))


def brigade(eid: int, position: int, xy: tuple[int, int], water: int) -> Entity:
    return Entity(E.FIRE_BRIGADE, eid, (
        Property.of(P.POSITION, position), Property.of(P.X, xy[0]), Property.of(P.Y, xy[1]),
        Property.of(P.WATER_QUANTITY, water), Property.of(P.HP, 10000), Property.of(P.BURIEDNESS, 0),
    ))


def strip_entities(water: int = 15000, hydrant: bool = False) -> list[Entity]:
    """Six roads 1..6 in a row; building 101 above road 1, refuge 200 above road 3, building 106 above
    road 6 (road 6 is a hydrant if `hydrant`), building 300 far away with walls only (unreachable)."""
    ents = []
    for k in range(6):
        rid = k + 1
        urn = E.HYDRANT if (hydrant and rid == 6) else E.ROAD
        top = {1: 101, 3: 200, 6: 106}.get(rid, 0)
        ents.append(area(urn, rid, k * ROAD, 0, (k + 1) * ROAD, ROAD,
                         left=rid - 1 if rid > 1 else 0, right=rid + 1 if rid < 6 else 0, top=top))
    ents.append(area(E.BUILDING, 101, 0, ROAD, ROAD, 2 * ROAD, bottom=1))
    ents.append(area(E.REFUGE, 200, 2 * ROAD, ROAD, 3 * ROAD, 2 * ROAD, bottom=3))
    ents.append(area(E.BUILDING, 106, 5 * ROAD, ROAD, 6 * ROAD, 2 * ROAD, bottom=6))
    ents.append(area(E.BUILDING, 300, 200000, 0, 210000, ROAD))
    ents.append(brigade(BRIGADE, 1, (5000, 5000), water))
    return ents


def strip_world(water: int = 15000, hydrant: bool = False, **cfg: str) -> WorldModel:
    return WorldModel.from_entities(strip_entities(water, hydrant), config(**cfg))
