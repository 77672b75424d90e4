"""`firebrigade report`: the account of a kernel run from its game log, ignition log and brigade traces."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from protocol import messages as m
from protocol.entities import ChangeSet, Config
from protocol.trace import TO_AGENT, TO_KERNEL, TraceWriter
from protocol.urn import EntityURN
from tools import cli
from tools.kernel import gamelog
from tools.kernel.gamelog import GameLog, read_game, replay_scores
from tools.report import BUDGET, analyse, format_text, read_ignition_out, read_traces, report_run

DATA = Path(__file__).parent / "data"
LOG = DATA / "test-fire-era-300.log.xz"


@pytest.fixture(scope="module")
def game() -> GameLog:
    return read_game(LOG)


@pytest.fixture(scope="module")
def rep(game):  # noqa: ANN001, ANN201
    return analyse(game, source="recorded")


def _episode(rep, building: int, start: int):  # noqa: ANN001, ANN202
    return next(e for e in rep.episodes if e.building == building and e.start == start)


# ------------------------------------------------------------------------------- the recorded run


def test_game_log_holds_the_recorded_run(game):
    assert game.steps == 300
    assert len(game.brigade_ids) == 4 and len(game.building_ids) == 37
    assert game.initial_ignition == {254, 905}
    assert set(game.refuge_ids) == {255, 960} and set(game.hydrant_ids) == {896, 927, 975}
    # Every brigade got a perception on every step (the log writes one per agent per step).
    assert all(len(game.seen[t]) == 4 for t in range(1, 301))


def test_extinguish_count_matches_a_plain_scan_of_the_commands(rep, game):
    """The log's command records decoded one by one, without the report's code."""
    sent = 0
    for number, payload in gamelog.records(LOG):
        if number != 3:
            continue
        for f, _wt, s, e in gamelog.iter_fields(payload, 0, len(payload)):
            if f == 2:
                msg = m.decode_message(payload[s:e])
                sent += isinstance(msg, m.AKExtinguish) and msg.agent_id in game.brigade_ids
    assert sent == rep.extinguish["total"] == 20
    # Checked by hand: steps 80 (both brigades, 944 out at 79) and 82 (947 out at 81) hit put-out buildings.
    assert rep.extinguish["at_non_burning_target"] == 3
    assert rep.headline["extinguish_non_burning_pct"] == 15.0
    assert rep.extinguish["accepted"] == 20 and rep.extinguish["rejected"] == 0
    assert rep.water == {"on_burning": 51000, "on_non_burning": 9000, "wetting": 0, "wasted_pct": 15.0}
    assert rep.extinguish["wetting"] == 0  # the recorded team had no wetting rule


def test_fire_steps_agree_with_the_score_replay(rep):
    """The score replay (another reader of the same log) counts the burning buildings of every step."""
    per_step = replay_scores(LOG)
    assert rep.fire_steps == sum(s.burning for s in per_step[:-1])  # steps 1..T-1 (seen at t+1)
    assert 0 < rep.fire_steps_unseen < rep.fire_steps
    assert rep.final_counts["burnt_out"] == per_step[-1].burnt_out == 27


def test_episodes_of_the_recorded_run(rep):
    # 254: initial fire, seen at step 2, watered by two brigades at step 3, code 5 at the end of step 3.
    e = _episode(rep, 254, 1)
    assert (e.cause, e.first_seen, e.first_water, e.end, e.end_code, e.shots, e.brigades) == \
        ("initial", 2, 3, 3, 5, 2, 2)
    assert e.outcome == "put out" and e.seen_after == 1 and e.water_after == 2
    # 905: the other initial fire, never seen, burnt out at step 50.
    e = _episode(rep, 905, 1)
    assert (e.cause, e.first_seen, e.first_water, e.end_code, e.outcome) == ("initial", None, None, 8, "burnt out")
    # 958: IGNITION flag in the updates of step 56, burning from 57, never seen.
    e = _episode(rep, 958, 57)
    assert (e.cause, e.first_seen, e.end, e.outcome) == ("random", None, 166, "burnt out")
    # 947: random at 80, put out at 81; lit again at 160 by its neighbours, burnt out at 226.
    assert (_episode(rep, 947, 80).cause, _episode(rep, 947, 80).outcome) == ("random", "put out")
    again = _episode(rep, 947, 160)
    assert (again.cause, again.reignition, again.end, again.outcome) == ("spread", True, 226, "burnt out")
    # The flag at 48 hit 905 while it burned: not an ignition.
    flag = next(f for f in rep.ignition_flags if f["building"] == 905)
    assert not flag["effective"] and flag["why_not"] == "fieryness 3 when flagged"
    refuge = next(f for f in rep.ignition_flags if f["building"] == 960)
    assert refuge["why_not"] == "not inflammable"


def test_budget_covers_every_brigade_step(rep):
    assert rep.budget_steps == (300 - 3 + 1) * 4  # commands count from kernel.agents.ignoreuntil = 3
    assert sum(rep.budget.values()) == rep.budget_steps
    ext = rep.budget["useful_extinguish"] + rep.budget["extinguish_not_burning"] + rep.budget["extinguish_rejected"]
    assert ext == rep.extinguish["total"]
    assert rep.budget["useful_extinguish"] == 17
    # This old recording had road blockades on: the brigades kept trying to walk and never moved.
    assert rep.budget_extra["moves_without_progress"] > 900
    cats = rep.categories[3:]
    assert (cats >= 0).all() and np.bincount(cats.ravel(), minlength=len(BUDGET)).tolist() == \
        [rep.budget[c] for c in BUDGET]


def test_headline_median_counts_never_seen_fires(rep):
    h = rep.headline
    roots = [e for e in rep.episodes if e.cause in ("initial", "random", "explosion")]
    assert h["roots"] == len(roots) == 9
    assert h["roots_never_seen"] == sum(1 for e in roots if e.first_seen is None) == 4
    assert h["median_ignition_to_first_seen_found_only"] == 1.0
    assert h["median_ignition_to_first_seen"] == 1.0  # 5 of 9 seen at +1: the median is still +1


def test_report_run_on_a_bare_log_and_json_round_trip(tmp_path):
    rep = report_run(LOG)
    assert rep.building_term == pytest.approx(0.4669, abs=1e-4)
    data = json.loads(json.dumps(rep.to_json()))
    assert data["headline"]["extinguish_commands"] == 20
    assert len(data["episodes"]) == len(rep.episodes)
    assert any("no ignition.out" in n for n in rep.notes)


# ------------------------------------------------------------------------------- a hand-made run


def _tiny(steps: int = 6) -> GameLog:
    """Buildings 10 and 11 (inflammable, 20 m apart), refuge 12; hydrant 20, road 21; brigades 1 and 2."""
    T = steps
    n, k = 3, 2
    g = GameLog(
        config={"fire.extinguish.max-distance": "50000", "fire.tank.maximum": "15000",
                "fire.extinguish.max-sum": "3000", "kernel.agents.ignoreuntil": "1",
                "fire.tank.refill_rate": "1500", "fire.tank.refill_hydrant_rate": "400"},
        building_ids=np.array([10, 11, 12]), building_urn=np.array([int(EntityURN.BUILDING)] * 2 +
                                                                   [int(EntityURN.REFUGE)]),
        building_xy=np.array([[0.0, 0.0], [20000.0, 0.0], [200000.0, 0.0]]),
        building_area=np.array([100.0, 100.0, 100.0]), floors=np.ones(3, dtype=np.int64),
        inflammable=np.array([True, True, False]), outlines=[np.zeros((0, 2))] * 3,
        initial_ignition=frozenset({10}),
        area_xy={10: (0.0, 0.0), 11: (20000.0, 0.0), 12: (200000.0, 0.0), 20: (100000.0, 0.0),
                 21: (10000.0, 30000.0)},
        refuge_ids=(12,), hydrant_ids=(20,), gas_station_ids=(), brigade_ids=(1, 2),
        fieryness=np.zeros((T + 1, n), dtype=np.int64), temperature=np.zeros((T + 1, n), dtype=np.int64),
        water=np.full((T + 1, k), 15000, dtype=np.int64), position=np.full((T + 1, k), 21, dtype=np.int64),
        brigade_xy=np.zeros((T + 1, k, 2)), hp=np.full((T + 1, k), 10000), buriedness=np.zeros((T + 1, k)),
        ignition_flags=[], seen=[{} for _ in range(T + 2)], heard=np.zeros((T + 2, k), dtype=np.int64),
        hearing=[{} for _ in range(T + 2)],
        actions=[{} for _ in range(T + 2)], speaks=[{} for _ in range(T + 2)],
    )
    for t in range(1, T + 2):
        g.seen[t] = {1: {}, 2: {}}
    return g


def test_acceptance_staleness_and_refill_classification():
    g = _tiny()
    # 10 burns at the end of steps 1-2 (initial), is out (code 5) from step 3; 11 burns from step 4 (flag at 3).
    g.fieryness[1:3, 0] = 2
    g.fieryness[3:, 0] = 5
    g.fieryness[4:, 1] = 1
    g.ignition_flags = [(3, 11)]
    g.seen[2][1] = {0: 2}  # brigade 1 sees 10 burning in its perception of step 2 (world at the end of 1)
    # step 2: brigade 1 extinguishes 10 (burning at the end of 1): accepted, tank 15000 -> 12000.
    g.actions[2][1] = m.AKExtinguish(agent_id=1, time=2, target=10, water=3000)
    g.water[2:, 0] = 12000
    # step 2: brigade 2 extinguishes 10 but its tank does not drop: rejected.
    g.actions[2][2] = m.AKExtinguish(agent_id=2, time=2, target=10, water=3000)
    # step 4: brigade 1 sprays 10 again, out since step 3 and never seen out: the stale lock.
    g.actions[4][1] = m.AKExtinguish(agent_id=1, time=4, target=10, water=3000)
    g.water[4:, 0] = 9000
    # step 3: brigade 2 walks toward 10, believed burning and still burning at the end of step 2.
    g.actions[3][2] = m.AKMove(agent_id=2, time=3, path=(21, 10))
    # step 5: brigade 2 walks to 10 again: believed burning, really out -> a stale trip.
    g.actions[5][2] = m.AKMove(agent_id=2, time=5, path=(21, 10))
    # step 6: brigade 1 heads for the hydrant with 9000 and no fire known near it: to refill.
    g.actions[6][1] = m.AKMove(agent_id=1, time=6, path=(21, 20))
    # steps 4, 6: brigade 2 rests at the road with water; at 6 while 11 burns unseen (at 4 nothing burns).
    g.actions[4][2] = m.AKRest(agent_id=2, time=4)
    g.actions[6][2] = m.AKRest(agent_id=2, time=6)
    rep = analyse(g, source="tiny")
    assert rep.extinguish["total"] == 3 and rep.extinguish["rejected"] == 1
    assert rep.extinguish["at_non_burning_target"] == 1
    assert rep.extinguish["non_burning_target_not_perceived_by_sender"] == 1
    assert rep.water["on_burning"] == 3000 and rep.water["on_non_burning"] == 3000
    b = rep.budget
    assert (b["useful_extinguish"], b["extinguish_rejected"], b["extinguish_not_burning"]) == (1, 1, 1)
    assert b["to_fire"] == 2 and rep.budget_extra["to_stale_fire"] == 1
    assert b["to_refill"] == 1
    assert b["rest"] == 2 and rep.budget_extra["rest_with_water_while_unseen_fire"] == 1
    assert b["no_command"] == 4  # brigade 1 at steps 1, 3, 5; brigade 2 at step 1
    e10 = _episode(rep, 10, 1)
    assert (e10.cause, e10.first_seen, e10.first_water, e10.end, e10.outcome) == ("initial", 2, 2, 3, "put out")
    e11 = _episode(rep, 11, 4)
    assert (e11.cause, e11.first_seen, e11.outcome) == ("random", None, "burning at the end")
    assert rep.headline["roots"] == 2 and rep.headline["roots_never_seen"] == 1
    assert rep.headline["median_ignition_to_first_seen"] is None  # half never seen: the median is "never"
    assert rep.headline["median_ignition_to_first_seen_found_only"] == 1.0
    # Fire-steps: 10 at the end of 1, 2; 11 at the end of 4, 5 (step 6 has no next perception); one seen.
    assert (rep.fire_steps, rep.fire_steps_unseen) == (4, 3)


def test_water_on_a_building_its_sender_saw_unburnt_is_wetting_not_a_ghost_shot():
    """The tactics' rule 6 pours water on heavy buildings that do not burn. A shot at a target the sender saw
    unburnt (or water-damaged) that step is counted as wetting, apart from shots at fires already out."""
    g = _tiny(5)
    g.fieryness[3:, 1] = 4  # 11 water-damaged from the first wetting on
    g.seen[2][1] = {1: 0}  # brigade 1 sees 11 unburnt, then water-damaged
    g.seen[3][1] = {1: 4}
    g.actions[2][1] = m.AKExtinguish(agent_id=1, time=2, target=11, water=3000)
    g.actions[3][1] = m.AKExtinguish(agent_id=1, time=3, target=11, water=3000)
    g.water[2:, 0] = 12000
    g.water[3:, 0] = 9000
    # Brigade 2 shoots 10 after it is out (code 5, and seen so): that one is a ghost shot.
    g.fieryness[1:3, 0] = 2
    g.fieryness[3:, 0] = 5
    g.seen[4][2] = {0: 5}
    g.actions[4][2] = m.AKExtinguish(agent_id=2, time=4, target=10, water=3000)
    g.water[4:, 1] = 12000
    rep = analyse(g, source="tiny")
    assert rep.extinguish["total"] == 3 and rep.extinguish["wetting"] == 2
    assert rep.extinguish["at_non_burning_target"] == 1
    assert rep.headline["extinguish_non_burning_pct"] == 100.0  # of the one shot meant for a fire
    assert rep.headline["wetting_commands"] == 2
    assert rep.water == {"on_burning": 0, "on_non_burning": 3000, "wetting": 6000, "wasted_pct": 100.0}
    assert rep.budget["wetting"] == 2 and rep.budget["extinguish_not_burning"] == 1
    # At the end 11 is water-damaged: it never burnt, and is not counted as put out (10 is).
    assert rep.final_counts == {"burning": 0, "put_out": 1, "burnt_out": 0, "never_burnt": 2, "water_damaged": 1}
    text = format_text(rep)
    assert "1 of 1; besides, 2 wetting shots" in text and "6000 kept in unburnt ones" in text
    assert "2 never burnt (1 of them water-damaged)" in text


def test_refill_at_a_refuge_counts_before_the_extinguish():
    g = _tiny(4)
    g.fieryness[1:, 1] = 1
    g.position[:, 0] = 12  # brigade 1 sits in the refuge
    g.water[:, 0] = 6000
    g.water[2:, 0] = 6000 + 1500 - 3000  # refilled 1500, then sprayed 3000 at step 2
    g.actions[2][1] = m.AKExtinguish(agent_id=1, time=2, target=11, water=3000)
    g.water[3:, 0] = 4500 + 1500
    g.actions[3][1] = m.AKRest(agent_id=1, time=3)
    rep = analyse(g, source="tiny")
    assert rep.extinguish["accepted"] == 1 and rep.extinguish["from_inside_refuge"] == 1
    assert rep.budget["refilling"] == 1


def test_ignition_out_flags_and_explosions(tmp_path):
    out = tmp_path / "ignition.out"
    out.write_text("\n".join([
        "INFO launcher : success",
        "INFO ignition.IgnitionSimulator : Timestep 4",
        "INFO ignition.IgnitionSimulator : explosion Gas Stations ",
        "INFO ignition.IgnitionSimulator : Ignating after shock ",
        "INFO ignition.IgnitionSimulator : Igniting Building (11)",
        "INFO ignition.IgnitionSimulator : Timestep 4 took 1 ms",
        "INFO ignition.IgnitionSimulator : Timestep 5",
        "INFO ignition.IgnitionSimulator : explosion Gas Stations ",
        "INFO ignition.IgnitionSimulator : Gas station (30) Ignited ==> explosion",
        "INFO ignition.IgnitionSimulator : Igniting Building (10)",
        "INFO ignition.IgnitionSimulator : Ignating after shock ",
        "INFO ignition.IgnitionSimulator : Timestep 5 took 1 ms",
    ]))
    ign = read_ignition_out(out)
    assert ign.flags == ((4, 11), (5, 10)) and ign.explosion_flags == {(5, 10)}
    g = _tiny(8)
    g.fieryness[5:, 1] = 1
    g.fieryness[6:, 0] = 1
    g.ignition_flags = [(4, 11)]  # the game log missed one: the report says so and follows ignition.out
    rep = analyse(g, source="tiny", ignition=ign)
    assert _episode(rep, 11, 5).cause == "random" and _episode(rep, 10, 6).cause == "explosion"
    assert any("ignition.out lists 2" in n for n in rep.notes)


def test_traces_count_commands_the_kernel_did_not_keep(tmp_path):
    g = _tiny(3)
    g.config["kernel.agents.think-time"] = "100"
    g.actions[1][1] = m.AKRest(agent_id=1, time=1)
    traces = tmp_path / "traces"
    traces.mkdir()
    w = TraceWriter(traces / "firebrigade-1.jsonl.gz", map="tiny", client="test", kernel="k", recorded="now")
    w.write_frame(TO_AGENT, m.KAConnectOK(request_id=1, agent_id=1, entities=(), config=Config({})).frame(), 0.0)
    for t, delay in ((1, 0.01), (2, 0.5)):  # step 2 answered after 500 ms: late, and the log has no action
        sense = m.KASense(agent_id=1, time=t, updates=ChangeSet(), hearing=())
        w.write_frame(TO_AGENT, sense.frame(), float(t))
        w.write_frame(TO_KERNEL, m.AKSpeak(agent_id=1, time=t, channel=1, message=b"abc").frame(), t + 0.001)
        w.write_frame(TO_KERNEL, m.AKRest(agent_id=1, time=t).frame(), t + delay)
    w.close()
    (s,) = read_traces(traces, g)
    assert (s.agent_id, s.senses, s.actions_sent, s.actions_not_kept, s.late) == (1, 2, 2, 1, 1)
    assert (s.speak_sent, s.speak_bytes) == (2, 6)
    assert s.response_ms_max == pytest.approx(500.0, abs=0.01)


# ------------------------------------------------------------------------------- the command


def test_cli_json_and_errors(tmp_path, capsys):
    assert cli.main(["report", str(LOG), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["headline"]["extinguish_non_burning_pct"] == 15.0 and data["png"] is None
    assert cli.main(["report", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such run directory" in err
    broken = tmp_path / "run" / "logs"
    broken.mkdir(parents=True)
    (broken / "rescue.log.xz").write_bytes(b"not a log")
    assert cli.main(["report", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "rescue.log.xz" in err


def test_cli_text_and_png(tmp_path, capsys):
    pytest.importorskip("matplotlib", reason="the figure needs the plot extra")
    png = tmp_path / "run.png"
    assert cli.main(["report", str(LOG), "--png", str(png)]) == 0
    out = capsys.readouterr().out
    assert "extinguish commands at non-burning targets: 15.0% (3 of 20)" in out
    assert "958@57" in out and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_per_building_summary(rep):
    per = rep.per_building()
    assert per["947"] == {"first_start": 80, "first_cause": "random", "fires": 2, "first_seen_after": 1,
                          "first_water_after": 1, "outcome": "burnt out", "end_code": 8}
    assert set(per) == {str(e.building) for e in rep.episodes}


def test_radio_summary_from_the_log():
    g = _tiny(3)
    for t in (1, 2):
        g.speaks[t] = {1: [m.AKSpeak(agent_id=1, time=t, channel=1, message=b"x" * 20)],
                       2: [m.AKSpeak(agent_id=2, time=t, channel=1, message=b"y" * 30)]}
    # Step 2 hears step 1's talk: brigade 1 hears 2 (and itself), 2 hears 1 emptied by the noise.
    g.hearing[2] = {1: [(1, 1, 20), (2, 1, 30)], 2: [(1, 1, 0), (2, 1, 30)]}
    g.hearing[3] = {1: [(2, 1, 30)], 2: [(1, 1, 20), (5, 0, 4)]}  # a civilian's voice does not count
    r = analyse(g, source="tiny").radio
    assert (r["reports_sent"], r["bytes_sent"], r["peak_channel_bytes_per_step"]) == (4, 100, 50)
    assert (r["heard_by_mates"], r["heard_empty"], r["delivered_pct"]) == (3, 1, 75.0)
