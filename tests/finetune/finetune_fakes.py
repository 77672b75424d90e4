"""A fake kernel launcher and a fake brigade runner, shaped like `tools.kernel.launch` and
`agent.client.run_brigades_sync`, for the live paths without Java.

The fake runner really drives the policy it is given through a few synthetic fire steps (so a learning
`QPolicy` really updates its table) and calls `end_episode`, as the client does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from agent.client import BrigadeResult, RunSummary
from agent.decision.reward import step_reward
from agent.fireview import BURNING, BURNT_OUT, HEATING, FireView, MapStatic


class FakeKernelError(Exception):
    pass


def small_static() -> MapStatic:
    xy = [(i * 25000.0, j * 25000.0) for j in range(3) for i in range(3)]
    n = len(xy)
    return MapStatic.build(building_ids=[100 + i for i in range(n)], building_xy=xy, ground_area=[100.0] * n,
                           floors=[1] * n, material=[0] * n, inflammable=[True] * n)


def view_at(static: MapStatic, time: int, fieryness: list[int]) -> FireView:
    return FireView(
        static=static, time=time, fieryness=np.asarray(fieryness, dtype=np.int64),
        temperature=np.zeros(static.n_buildings), civilian_ids=np.zeros(0, dtype=np.int64),
        civilian_xy=np.zeros((0, 2)), civilian_building=np.zeros(0, dtype=np.int64),
        civilian_hp=np.zeros(0, dtype=np.int64), civilian_damage=np.zeros(0, dtype=np.int64),
        brigade_ids=np.asarray([900, 901], dtype=np.int64), brigade_xy=np.asarray([[0.0, 0.0], [50000.0, 0.0]]),
        brigade_water=np.asarray([15000, 15000], dtype=np.int64),
    )


# A fire that spreads then burns out: the policy sees fire at every step but the last.
FIRE_STEPS = [
    [HEATING, 0, 0, 0, 0, 0, 0, 0, 0],
    [BURNING, HEATING, 0, 0, 0, 0, 0, 0, 0],
    [BURNING, BURNING, 0, HEATING, 0, 0, 0, 0, 0],
    [BURNT_OUT, BURNING, 0, BURNING, 0, 0, 0, 0, 0],
    [BURNT_OUT, BURNT_OUT, 0, BURNT_OUT, 0, 0, 0, 0, 0],
]


@dataclass
class FakeResult:
    score: float
    building_term: float
    civilian_term: float
    steps: int
    log_dir: Path | None = None
    brigade_steps: int | None = None  # the kernel's count of brigade-steps and of those missed
    missed_brigade_steps: int | None = None
    missed_by_brigade: dict[str, list[int]] = field(default_factory=dict)


@dataclass
class FakeKernel:
    port: int
    result: FakeResult | None
    wait_error: Exception | None = None
    stopped: bool = False

    def wait(self, timeout: float | None = None) -> FakeResult:
        if self.wait_error is not None:
            raise self.wait_error
        return self.result

    def stop(self) -> None:
        self.stopped = True

    def __enter__(self) -> FakeKernel:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


@dataclass
class FakeLauncher:
    """`launch(rcrs_home, map, **kwargs)`; scripted failures by call number (1-based)."""

    launch_errors: dict[int, Exception] = field(default_factory=dict)
    wait_errors: dict[int, Exception] = field(default_factory=dict)
    scores: list[float] = field(default_factory=list)
    missed: dict[int, dict[str, list[int]]] = field(default_factory=dict)  # call -> brigade id -> missed steps
    calls: list[dict] = field(default_factory=list)
    kernels: list[FakeKernel] = field(default_factory=list)

    def __call__(self, rcrs_home, map, **kwargs) -> FakeKernel:
        self.calls.append({"rcrs_home": rcrs_home, "map": map, **kwargs})
        n = len(self.calls)
        if n in self.launch_errors:
            raise self.launch_errors[n]
        score = self.scores[n - 1] if n - 1 < len(self.scores) else 1.0 + 0.1 * n
        missed = self.missed.get(n, {"900": [], "901": []})
        result = FakeResult(score, score / 2, 2.0, len(FIRE_STEPS), brigade_steps=200,
                            missed_brigade_steps=sum(len(v) for v in missed.values()), missed_by_brigade=missed)
        k = FakeKernel(port=27000 + n, result=result, wait_error=self.wait_errors.get(n))
        self.kernels.append(k)
        return k


@dataclass
class FakeRunner:
    """`run_brigades_sync(host, port, n, policy, **kw)`: two brigades decide on every synthetic step."""

    summaries: dict[int, dict] = field(default_factory=dict)  # call number -> RunSummary field overrides
    calls: list[dict] = field(default_factory=list)

    def __call__(self, host, port, brigades, policy, **kwargs) -> RunSummary:
        self.calls.append({"host": host, "port": port, "brigades": brigades, "policy": policy, **kwargs})
        static = small_static()
        reward = 0.0
        chosen = 0
        for t, fier in enumerate(FIRE_STEPS[:-1], start=1):
            view = view_at(static, t, fier)
            reward += step_reward(view).total
            for me in (0, 1):
                if policy.choose(view, me) is not None:
                    chosen += 1
        final = view_at(static, len(FIRE_STEPS), FIRE_STEPS[-1])
        if hasattr(policy, "end_episode"):
            policy.end_episode(final)
        results = [BrigadeResult(request_id=1, agent_id=900, end_reason="shutdown", steps=len(FIRE_STEPS),
                                 commands={"Extinguish": chosen}),
                   BrigadeResult(request_id=2, agent_id=901, end_reason="shutdown", steps=len(FIRE_STEPS)),
                   BrigadeResult(request_id=3, end_reason="refused", detail="No more agents")]
        fields = dict(brigades=results, refused="No more agents", reason="2 brigade(s): shutdown", exit_code=0,
                      steps=len(FIRE_STEPS), extinguish_sent=chosen, reward_sum=reward, seconds=0.01)
        fields.update(self.summaries.get(len(self.calls), {}))
        return RunSummary(**fields)
