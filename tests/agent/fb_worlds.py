"""Hand-made small worlds for the agent tests, built from protocol entities as a kernel would send them."""

from __future__ import annotations

from agent.world import WorldModel
from protocol.entities import ChangeSet, Config, Edge, Entity, EntityChange, Property
from protocol.messages import KASense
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


def area(urn: int, eid: int, x0: int, y0: int, x1: int, y1: int, ground: int = 100, **sides: int) -> Entity:
    props = [Property.of(P.X, (x0 + x1) // 2), Property.of(P.Y, (y0 + y1) // 2),
             Property.of(P.EDGES, square(x0, y0, x1, y1, **sides))]
    if urn not in (E.ROAD, E.HYDRANT):
        props += [Property.of(P.FLOORS, 1), Property.of(P.BUILDING_CODE, 0),
                  Property.of(P.BUILDING_AREA_GROUND, ground), Property.of(P.BUILDING_AREA_TOTAL, ground),
                  Property.of(P.IMPORTANCE, 1)]
    return Entity(urn, eid, tuple(props))


def brigade(eid: int, position: int, xy: tuple[int, int], water: int) -> Entity:
    return Entity(E.FIRE_BRIGADE, eid, (
        Property.of(P.POSITION, position), Property.of(P.X, xy[0]), Property.of(P.Y, xy[1]),
        Property.of(P.WATER_QUANTITY, water), Property.of(P.HP, 10000), Property.of(P.BURIEDNESS, 0),
    ))


def strip_entities(water: int = 15000, hydrant: bool | int = False, area_101: int = 100) -> list[Entity]:
    """Six roads 1..6 in a row; building 101 above road 1, refuge 200 above road 3, building 106 above
    road 6, building 300 far away with walls only (unreachable). `hydrant`: True makes road 6 a hydrant,
    a road id makes that road one. `area_101`: building 101's ground area, m²."""
    hydrant_road = 6 if hydrant is True else (int(hydrant) if hydrant else 0)
    ents = []
    for k in range(6):
        rid = k + 1
        urn = E.HYDRANT if rid == hydrant_road else E.ROAD
        top = {1: 101, 3: 200, 6: 106}.get(rid, 0)
        ents.append(area(urn, rid, k * ROAD, 0, (k + 1) * ROAD, ROAD,
                         left=rid - 1 if rid > 1 else 0, right=rid + 1 if rid < 6 else 0, top=top))
    ents.append(area(E.BUILDING, 101, 0, ROAD, ROAD, 2 * ROAD, ground=area_101, bottom=1))
    ents.append(area(E.REFUGE, 200, 2 * ROAD, ROAD, 3 * ROAD, 2 * ROAD, bottom=3))
    ents.append(area(E.BUILDING, 106, 5 * ROAD, ROAD, 6 * ROAD, 2 * ROAD, bottom=6))
    ents.append(area(E.BUILDING, 300, 200000, 0, 210000, ROAD))
    ents.append(brigade(BRIGADE, 1, (5000, 5000), water))
    return ents


def strip_world(water: int = 15000, hydrant: bool | int = False, area_101: int = 100, **cfg: str) -> WorldModel:
    return WorldModel.from_entities(strip_entities(water, hydrant, area_101), config(**cfg))


def sense(world: WorldModel, time: int, seen: dict[int, int | tuple[int, int]] | None = None,
          me: tuple[int, int] | None = None, water: int | None = None) -> None:
    """Fold in a KASense at `time`: buildings `seen` (id -> fieryness, or (fieryness, temperature)) and
    optionally brigade `me[0]` standing at the centre of area `me[1]` (with `water`)."""
    changes = []
    for b, f in (seen or {}).items():
        fier, temp = f if isinstance(f, tuple) else (f, 20 if f == 0 else 100)
        changes.append(EntityChange(E.BUILDING, b, (Property.of(P.FIERYNESS, fier), Property.of(P.TEMPERATURE, temp))))
    if me is not None:
        x, y = world.centre_of(me[1])
        props = [Property.of(P.POSITION, me[1]), Property.of(P.X, int(x)), Property.of(P.Y, int(y))]
        if water is not None:
            props.append(Property.of(P.WATER_QUANTITY, water))
        changes.append(EntityChange(E.FIRE_BRIGADE, me[0], tuple(props)))
    world.merge_sense(KASense(agent_id=me[0] if me else BRIGADE, time=time, updates=ChangeSet(changes=tuple(changes))))
