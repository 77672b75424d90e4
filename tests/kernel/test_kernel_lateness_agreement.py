"""The client's own lateness count against the kernel's, on a recorded run where brigades did miss.

`sakae-think-20.*`: Sakae fire-era, 12 brigades in one process, think time 20 ms, 120 steps, kernel seed 1
(`firebrigade kernel --map sakae-fire-era --think-time 20 --timesteps 120 --then "firebrigade connect
--brigades all --json"`): the game log trimmed by `trim_for_missed_steps`, and the `late_steps` of the
client's JSON. The kernel's think time starts once it has queued every KASense; on that loaded machine its
writer threads delivered them late, which the client cannot see: so the client's count is a lower bound,
and what it counts must be misses the kernel counted too.
"""

from __future__ import annotations

import json
from pathlib import Path

from agent.client import is_late
from tools.kernel.gamelog import missed_steps

DATA = Path(__file__).parent / "data"


def test_every_late_answer_the_client_counted_is_a_step_the_kernel_missed():
    kernel = missed_steps(DATA / "sakae-think-20.log.xz")
    client = json.loads((DATA / "sakae-think-20.client.json").read_text())
    assert kernel.think_time_ms == 20 and kernel.brigade_steps == 12 * 118
    assert kernel.total == 658  # what that game log says
    brigades = {b["agent_id"]: set(b["late_steps"]) for b in client["brigades"]}
    assert set(brigades) == set(kernel.missed)  # the same twelve brigades, by the kernel's ids
    assert client["late_brigade_steps"] == sum(len(v) for v in brigades.values()) > 0
    flagged = sum(len(v) for v in brigades.values())
    confirmed = sum(len(v & set(kernel.missed[b])) for b, v in brigades.items())
    assert confirmed >= 0.98 * flagged  # two answers the client saw as late still made it (clocks differ by ms)
    assert flagged <= kernel.total
    # Per brigade too: no brigade counts more than the kernel counted for it (but for those two).
    assert sum(max(0, len(v) - len(kernel.missed[b])) for b, v in brigades.items()) <= 2


def test_the_lateness_rule_is_strictly_after_the_think_time():
    assert not is_late(20.0, 20) and is_late(20.01, 20) and not is_late(0.0, 60)
