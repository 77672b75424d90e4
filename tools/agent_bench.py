"""Measurements behind `firebrigade bench agent`: the live agent's per-step cost and its world-build time.

Per step, what the client does with one KASense: decode it, merge it into the world, build the FireView and
decide (tactics + strategy), encode the command. The radio team's extra work is timed apart (`radio_p50_ms`):
fold a mate's report into the world (the brigade's own report of the step before, as if a mate had sent it)
and build and encode this step's report. Beside it, the bare protobuf parse of the same payload
(`MessageProto.FromString`), measured in the same run, so the ratio means something on any machine, and the
same step with every entity change decoded afresh (`cold_p50_ms`: the change memo emptied before each KASense).

There is no recorded Sakae trace, so a Sakae KAConnectOK is synthesised from the GML map (via
`sim_lite.gml.load_map`) the way the kernel's registrar builds one (PROTOCOL.md §4.2): every road and
building with its outline, centre and building attributes, the non-civilian humans with X/Y/POSITION/water,
our own brigade complete, and the agent config from the map's config files.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agent.brigade import Brigade, to_message
from agent.radio import Radio
from agent.world import WorldModel
from protocol import schema
from protocol._values import clear_change_memo
from protocol.entities import Config, Edge, Entity, Property
from protocol.messages import AKSpeak, KAConnectOK, KASense, decode_message, encode_message
from protocol.trace import iter_trace, read_trace
from protocol.urn import EntityURN as E
from protocol.urn import PropertyURN as P


@dataclass
class StepTiming:
    trace: str
    steps: int
    p50_ms: float
    p95_ms: float
    bare_p50_ms: float
    bare_p95_ms: float
    radio_p50_ms: float | None = None  # the radio team's extra per step (None: the trace's world has no radio)
    # The same step with every entity change decoded afresh (the change memo emptied before each KASense): what
    # a step costs when all it sees is new, and the reference for what the memo saves.
    cold_p50_ms: float | None = None

    @property
    def ratio_p50(self) -> float:
        return self.p50_ms / self.bare_p50_ms if self.bare_p50_ms > 0 else float("inf")

    def to_json(self) -> dict:
        return {"trace": self.trace, "steps": self.steps, "p50_ms": self.p50_ms, "p95_ms": self.p95_ms,
                "bare_parse_p50_ms": self.bare_p50_ms, "bare_parse_p95_ms": self.bare_p95_ms,
                "ratio_p50": self.ratio_p50, "radio_p50_ms": self.radio_p50_ms, "cold_p50_ms": self.cold_p50_ms}


@dataclass
class BuildTiming:
    map: str
    payload_bytes: int
    entities: int
    decode_ms: float
    build_ms: float  # WorldModel (with MapStatic and the area graph) from the decoded message
    bare_parse_ms: float
    # The same, as CPU time of this thread: on a shared machine wall time of a 20 ms job includes
    # time slices given to other processes, CPU time does not.
    decode_cpu_ms: float = 0.0
    build_cpu_ms: float = 0.0

    @property
    def total_ms(self) -> float:
        return self.decode_ms + self.build_ms

    def to_json(self) -> dict:
        return {"map": self.map, "payload_bytes": self.payload_bytes, "entities": self.entities,
                "decode_ms": self.decode_ms, "build_ms": self.build_ms, "decode_plus_build_ms": self.total_ms,
                "bare_parse_ms": self.bare_parse_ms, "decode_cpu_ms": self.decode_cpu_ms,
                "build_cpu_ms": self.build_cpu_ms}


def _kernel_payloads(path: Path) -> tuple[bytes | None, list[bytes]]:
    ok, senses = None, []
    for f in read_trace(path).frames:
        if f.dir != "to_agent":
            continue
        msg = decode_message(f.payload)
        if isinstance(msg, KAConnectOK) and ok is None:
            ok = f.payload
        elif isinstance(msg, KASense):
            senses.append(f.payload)
    return ok, senses


def _best_of(fn: Callable[[], object], repeats: int, clock: Callable[[], float] = time.perf_counter) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best * 1000.0


def time_steps(path: Path, make_policy: Callable[[], object], passes: int = 5) -> StepTiming | None:
    """Per-step agent cost over one trace's KASense frames (a fresh world per pass), and the bare parse."""
    ok_payload, senses = _kernel_payloads(path)
    if ok_payload is None or not senses:
        return None
    ok = decode_message(ok_payload)
    parse = schema.MessageProto.FromString
    agent: list[float] = []
    bare: list[float] = []
    talk: list[float] = []
    clock = time.perf_counter
    gc_was = gc.isenabled()
    gc.disable()  # measure the work, not the collector's timing luck
    try:
        for _ in range(passes):
            clear_change_memo()  # every pass starts as a connection does, with nothing decoded yet
            world = WorldModel.from_connect_ok(ok)
            brigade = Brigade(ok.agent_id, world, make_policy())
            radio = Radio.for_world(ok.agent_id, world)
            mate_says: AKSpeak | None = None
            for payload in senses:
                t0 = clock()
                parse(payload)
                t1 = clock()
                sense = _agent_step(world, brigade, payload)
                t2 = clock()
                bare.append(t1 - t0)
                agent.append(t2 - t1)
                if radio is not None:
                    t2 = clock()
                    if mate_says is not None:
                        radio.hear(KASense(agent_id=brigade.id, time=sense.time, updates=sense.updates,
                                           hearing=(mate_says,)))
                    said = [encode_message(c) for c in radio.commands(sense.time, sense, brigade.search_target,
                                                                      brigade.target)]
                    t3 = clock()
                    talk.append(t3 - t2)
                    if said:
                        own = decode_message(said[-1])
                        mate_says = AKSpeak(agent_id=brigade.id + 1, time=own.time, channel=own.channel,
                                            message=own.message)
        cold = _cold_pass(ok, senses, make_policy, clock)
    finally:
        if gc_was:
            gc.enable()
    a = np.asarray(agent) * 1000.0
    b = np.asarray(bare) * 1000.0
    return StepTiming(path.name, len(senses), float(np.percentile(a, 50)), float(np.percentile(a, 95)),
                      float(np.percentile(b, 50)), float(np.percentile(b, 95)),
                      float(np.percentile(np.asarray(talk) * 1000.0, 50)) if talk else None,
                      float(np.percentile(np.asarray(cold) * 1000.0, 50)))


def _cold_pass(ok: KAConnectOK, senses: list[bytes], make_policy: Callable[[], object],
               clock: Callable[[], float]) -> list[float]:
    """One pass of `time_steps`' step with the change memo emptied before every KASense (not timed)."""
    world = WorldModel.from_connect_ok(ok)
    brigade = Brigade(ok.agent_id, world, make_policy())
    out = []
    for payload in senses:
        clear_change_memo()
        t0 = clock()
        _agent_step(world, brigade, payload)
        out.append(clock() - t0)
    clear_change_memo()
    return out


def _agent_step(world: WorldModel, brigade: Brigade, payload: bytes) -> KASense:
    """What the agent does with one KASense: decode it, merge it, decide, encode the command."""
    sense = decode_message(payload)
    world.merge_sense(sense)
    action = brigade.decide(sense.time)
    if action is not None:
        encode_message(to_message(action, brigade.id, sense.time))
    return sense


def time_world_build(name: str, ok_payload: bytes, repeats: int = 5) -> BuildTiming:
    ok = decode_message(ok_payload)
    decode_ms = _best_of(lambda: decode_message(ok_payload), repeats)
    build_ms = _best_of(lambda: WorldModel.from_connect_ok(ok), repeats)
    bare_ms = _best_of(lambda: schema.MessageProto.FromString(ok_payload), repeats)
    decode_cpu = _best_of(lambda: decode_message(ok_payload), repeats, time.thread_time)
    build_cpu = _best_of(lambda: WorldModel.from_connect_ok(ok), repeats, time.thread_time)
    return BuildTiming(name, len(ok_payload), len(ok.entities), decode_ms, build_ms, bare_ms, decode_cpu, build_cpu)


@dataclass
class PathTiming:
    map: str
    brigades: int
    first_ms: float  # the first query towards a target: builds its shortest-path tree
    later_p50_ms: float  # every other brigade's query towards the same target
    later_p95_ms: float

    def to_json(self) -> dict:
        return {"map": self.map, "brigades": self.brigades, "first_query_ms": self.first_ms,
                "later_p50_ms": self.later_p50_ms, "later_p95_ms": self.later_p95_ms}


def time_team_paths(name: str, ok_payload: bytes, rng: np.random.Generator) -> PathTiming:
    """Every brigade of the map asks for a path into range of one building (a fresh world each time)."""
    ok = decode_message(ok_payload)
    world = WorldModel.from_connect_ok(ok)
    starts = [world.position_of(e.id) for e in ok.entities if e.urn == E.FIRE_BRIGADE]
    target = int(rng.choice(world.static.building_ids))
    point = tuple(world.static.building_xy[world.static.index_of[target]])
    radius = float(world.config.fire.max_distance)
    times = []
    for start in starts:
        t0 = time.perf_counter()
        world.graph.path_into_range(start, point, radius)
        times.append((time.perf_counter() - t0) * 1000.0)
    later = np.asarray(times[1:] or [0.0])
    return PathTiming(name, len(starts), times[0], float(np.percentile(later, 50)),
                      float(np.percentile(later, 95)))


# ------------------------------------------------------------------------------------------- Sakae


AGENT_CONFIG_KEYS = (
    "kernel.agents.think-time", "kernel.agents.ignoreuntil", "kernel.startup.connect-time",
    "fire.tank.maximum", "fire.tank.refill_rate", "fire.tank.refill_hydrant_rate", "fire.extinguish.max-sum",
    "fire.extinguish.max-distance", "perception.los.max-distance", "perception.los.precision.hp",
    "perception.los.precision.damage", "comms.channels.count", "comms.channels.max.platoon",
    "comms.channels.max.centre", "clear.repair.rate", "clear.repair.distance", "clear.repair.rad",
)


def _edges(ring: np.ndarray, aid: int, owners: dict[tuple, list[int]], neighbours: set[int]) -> tuple[Edge, ...]:
    pts = [(int(round(x)), int(round(y))) for x, y in ring]
    out = []
    for k, a in enumerate(pts):
        b = pts[(k + 1) % len(pts)]
        across = [o for o in owners.get(frozenset((a, b)), ()) if o != aid and o in neighbours]
        out.append(Edge(a[0], a[1], b[0], b[1], across[0] if across else 0))
    return tuple(out)


def synthesise_connect_ok(map_dir: Path, scenario: Path | None = None, *, seed: int = 1) -> bytes:
    """A KAConnectOK payload for a brigade on the map, as the kernel would send it (PROTOCOL.md §4.2)."""
    from sim_lite.gml import load_map

    city = load_map(map_dir, scenario)
    rng = np.random.default_rng(seed)
    rings: dict[int, np.ndarray] = {}
    for i, b in enumerate(city.building_ids):
        rings[int(b)] = city.building_apexes[i]
    for i, r in enumerate(city.road_ids):
        rings[int(r)] = city.road_apexes[i]
    owners: dict[frozenset, list[int]] = {}
    for aid, ring in rings.items():
        pts = [(int(round(x)), int(round(y))) for x, y in ring]
        for k, a in enumerate(pts):
            owners.setdefault(frozenset((a, pts[(k + 1) % len(pts)])), []).append(aid)
    entities: list[Entity] = []
    for i, bid in enumerate(city.building_ids):
        bid = int(bid)
        nbs = set(city.area_neighbours.get(bid, ()))
        urn = int(city.building_urn[i])
        props = [
            Property.of(P.X, int(city.building_xy[i, 0])), Property.of(P.Y, int(city.building_xy[i, 1])),
            Property.of(P.EDGES, _edges(rings[bid], bid, owners, nbs)),
            Property.of(P.FLOORS, int(city.floors[i])), Property.of(P.BUILDING_ATTRIBUTES, 0),
            Property.of(P.BUILDING_CODE, int(city.code[i])),
            Property.of(P.BUILDING_AREA_GROUND, int(city.ground_area[i])),
            Property.of(P.BUILDING_AREA_TOTAL, int(city.ground_area[i] * city.floors[i])),
            Property.of(P.IMPORTANCE, int(city.importance[i])), Property.of(P.CAPACITY, 0),
        ]
        if urn == E.REFUGE:
            props += [Property.of(P.BED_CAPACITY, 1000), Property.of(P.OCCUPIED_BEDS, 0),
                      Property.of(P.REFILL_CAPACITY, 1000), Property.of(P.WAITING_LIST_SIZE, 0)]
        entities.append(Entity(urn, bid, tuple(props)))
    for i, rid in enumerate(city.road_ids):
        rid = int(rid)
        nbs = set(city.area_neighbours.get(rid, ()))
        entities.append(Entity(int(city.road_urn[i]), rid, (
            Property.of(P.X, int(city.road_xy[i, 0])), Property.of(P.Y, int(city.road_xy[i, 1])),
            Property.of(P.EDGES, _edges(rings[rid], rid, owners, nbs)),
        )))
    from sim_lite.rcrs_cfg import read_cfgs

    # Every .cfg of the map's config folder; reversed name order so the first file by name wins a clash.
    cfg = read_cfgs(sorted((Path(map_dir) / "config").glob("*.cfg"), reverse=True))
    tank = int(cfg.get("fire.tank.maximum", "15000"))
    xy = {int(a): (int(x), int(y)) for a, (x, y) in zip(city.building_ids, city.building_xy, strict=True)}
    xy.update({int(a): (int(x), int(y)) for a, (x, y) in zip(city.road_ids, city.road_xy, strict=True)})
    scen = city.scenario
    ids = iter(rng.choice(2**30, size=len(scen.fire_brigades) + len(scen.police_forces)
                          + len(scen.ambulance_teams), replace=False) + 1_000_000)
    me = None
    for urn, places in ((E.FIRE_BRIGADE, scen.fire_brigades), (E.POLICE_FORCE, scen.police_forces),
                        (E.AMBULANCE_TEAM, scen.ambulance_teams)):
        for place in places:
            hid = int(next(ids))
            x, y = xy[int(place)]
            props = [Property.of(P.X, x), Property.of(P.Y, y), Property.of(P.POSITION, int(place))]
            if urn == E.FIRE_BRIGADE:
                props.append(Property.of(P.WATER_QUANTITY, tank))
                if me is None:
                    me = hid
                    props += [Property.of(P.HP, 10000), Property.of(P.DAMAGE, 0), Property.of(P.BURIEDNESS, 0),
                              Property.of(P.STAMINA, 10000), Property.of(P.DIRECTION, 0),
                              Property.of(P.TRAVEL_DISTANCE, 0), Property.of(P.POSITION_HISTORY, ())]
            entities.append(Entity(urn, hid, tuple(props)))
    if me is None:
        raise ValueError(f"{map_dir}: the scenario has no fire brigade")
    order = rng.permutation(len(entities))  # the registrar's order is arbitrary
    config = Config({k: cfg[k] for k in AGENT_CONFIG_KEYS if k in cfg})
    ok = KAConnectOK(request_id=1, agent_id=me, entities=tuple(entities[i] for i in order), config=config)
    return encode_message(ok)


# ------------------------------------------------------------------------------------------- a team on Sakae


@dataclass
class TeamStepTiming:
    """Per team step (every brigade's KASense of one step: decode, merge, decide, encode), one process."""

    trace: str
    brigades: int
    steps: int
    p50_ms: float  # CPU time of this thread
    p95_ms: float
    p99_ms: float
    max_ms: float
    bare_p99_ms: float  # the same step's bare protobuf parses, summed
    wall_p99_ms: float

    @property
    def ratio_p99(self) -> float:
        return self.p99_ms / self.bare_p99_ms if self.bare_p99_ms > 0 else float("inf")

    def to_json(self) -> dict:
        return {"trace": self.trace, "brigades": self.brigades, "steps": self.steps, "p50_ms": self.p50_ms,
                "p95_ms": self.p95_ms, "p99_ms": self.p99_ms, "max_ms": self.max_ms,
                "bare_parse_p99_ms": self.bare_p99_ms, "ratio_p99": self.ratio_p99, "wall_p99_ms": self.wall_p99_ms}


def team_traces(folder: Path) -> list[Path]:
    """A team's rcrs-trace/1 files (``firebrigade-N.jsonl.gz`` as `connect --record` names them), in N order."""
    def number(p: Path) -> int:
        stem = p.name.split(".")[0]
        return int(stem.rsplit("-", 1)[1]) if stem.rsplit("-", 1)[-1].isdigit() else 0
    return sorted(folder.glob("*firebrigade-*.jsonl.gz"), key=number)


def _team_payloads(folder: Path, max_steps: int | None = None) -> list[tuple[bytes, dict[int, bytes]]]:
    """(KAConnectOK payload, {step: KASense payload}) per connection that got an entity, in connect order."""
    out = []
    for path in team_traces(folder):
        ok, senses = None, {}
        for f in iter_trace(path):
            if max_steps is not None and len(senses) >= max_steps:
                break
            if f.dir != "to_agent":
                continue
            msg = decode_message(f.payload)
            if isinstance(msg, KAConnectOK) and ok is None:
                ok = f.payload
            elif isinstance(msg, KASense):
                senses[int(msg.time)] = f.payload
        if ok is not None:
            out.append((ok, senses))
    return out


def time_team_steps(folder: Path, make_policy: Callable[[], object],
                    max_steps: int | None = None) -> TeamStepTiming | None:
    """Replay a recorded team (one shared world, as `agent.client` plays it) and time each team step.

    The world and the brigades are built first and the collector is told to leave them alone
    (`gc.freeze`), as the client does once its brigades are connected; then every step merges and decides
    for each brigade in connect order.
    """
    team_data = _team_payloads(folder, max_steps)
    if not team_data:
        return None
    oks = [decode_message(ok) for ok, _ in team_data]
    world = WorldModel.from_connect_ok(oks[0])
    for ok in oks[1:]:
        world.add_agent(ok)
    team = [int(ok.agent_id) for ok in oks]
    policy = make_policy()
    brigades = [Brigade(ok.agent_id, world, policy, team) for ok in oks]
    steps = sorted(set().union(*(s.keys() for _, s in team_data)))[:max_steps]
    parse = schema.MessageProto.FromString
    cpu, wall, bare = [], [], []
    clear_change_memo()
    gc.collect()
    gc.freeze()
    try:
        for t in steps:
            parse_s = 0.0
            for _, senses in team_data:
                payload = senses.get(t)
                if payload is not None:
                    p0 = time.thread_time()
                    parse(payload)
                    parse_s += time.thread_time() - p0
            c0, w0 = time.thread_time(), time.perf_counter()
            for brigade, (_, senses) in zip(brigades, team_data, strict=True):
                payload = senses.get(t)
                if payload is None:
                    continue
                sense = decode_message(payload)
                world.merge_sense(sense)
                action = brigade.decide(sense.time)
                if action is not None:
                    encode_message(to_message(action, brigade.id, sense.time))
            cpu.append(time.thread_time() - c0)
            wall.append(time.perf_counter() - w0)
            bare.append(parse_s)
    finally:
        gc.unfreeze()
    c = np.asarray(cpu) * 1000.0
    return TeamStepTiming(folder.name, len(brigades), len(steps), float(np.percentile(c, 50)),
                          float(np.percentile(c, 95)), float(np.percentile(c, 99)), float(c.max()),
                          float(np.percentile(np.asarray(bare) * 1000.0, 99)),
                          float(np.percentile(np.asarray(wall) * 1000.0, 99)))


def trim_team_traces(src: Path, dst: Path) -> list[Path]:
    """Keep of a recorded team what `time_team_steps` reads: the first connection's KAConnectOK whole, the
    others' with only their humans (the map is the same), and every KASense. To ship a recording small."""
    from protocol.trace import TraceWriter

    dst.mkdir(parents=True, exist_ok=True)
    written = []
    for k, (ok_payload, senses) in enumerate(_team_payloads(src), 1):
        ok = decode_message(ok_payload)
        if k > 1:
            ok = KAConnectOK(request_id=ok.request_id, agent_id=ok.agent_id,
                             entities=tuple(e for e in ok.entities if e.urn in _HUMANS), config=ok.config)
            ok_payload = encode_message(ok)
        path = dst / f"sakae-firebrigade-{k}.jsonl.gz"
        with TraceWriter(path, map=src.name, client="firebrigade.agent (python), trimmed by trim_team_traces",
                         kernel="rcrs-server", recorded="see the folder's README", flush_every=1000) as w:
            w.write_frame("to_agent", len(ok_payload).to_bytes(4, "big") + ok_payload, 0.0)
            for t in sorted(senses):
                w.write_frame("to_agent", len(senses[t]).to_bytes(4, "big") + senses[t], float(t))
        written.append(path)
    return written


_HUMANS = frozenset((E.FIRE_BRIGADE, E.POLICE_FORCE, E.AMBULANCE_TEAM, E.CIVILIAN))
