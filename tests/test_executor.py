"""The executor interface: serial, local process pool and Ray give the serial run's results, in task order;
a killed worker loses only its task; the status line counts done, running and failed tasks."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tools import cli, evaluation
from tools import executor as ex
from tools.kernel.checkout import NodeHomes
from tools.kernel.errors import NotABuiltCheckoutError
from tools.progress import StatusLine

REPO = Path(__file__).resolve().parent.parent

# A small case set: a generated held-out city and the real test map, a learnt table and two fixed rules.
SCENARIOS = ["heldout-3fires", "test-4fires"]
STRATEGIES = ["qtable", "adf", "random"]
SEEDS = 3


def fingerprint(ev: evaluation.Evaluation) -> list:
    """Everything an evaluation computed, in order (wall times aside), as JSON: floats round-trip exactly."""
    rows = [[o.scenario, o.strategy, o.seed, o.score,
             {k: v for k, v in o.result.to_json().items() if k != "seconds"}] for o in ev.outcomes]
    return json.loads(json.dumps(rows))


def evaluate(executor=None) -> evaluation.Evaluation:
    from tools.cmd_evaluate import default_qtable

    table = cli.load_qtable(default_qtable())
    return evaluation.evaluate(table, SCENARIOS, seeds=SEEDS, strategies=STRATEGIES, executor=executor)


@pytest.fixture(scope="module")
def serial(maps_dir) -> list:
    return fingerprint(evaluate())


def test_pool_of_two_equals_the_serial_run_bit_for_bit(serial, capsys):
    pool = ex.ProcessPool(2)
    try:
        got = fingerprint(evaluate(pool))
    finally:
        pool.close()
    assert got == serial
    args = ["evaluate", "--scenarios", *SCENARIOS, "--strategies", *STRATEGIES[1:], "--seeds", str(SEEDS),
            "--json", "--quiet"]
    assert cli.main(args) == 0
    one = json.loads(capsys.readouterr().out)
    assert cli.main([*args, "--workers", "2"]) == 0
    assert json.loads(capsys.readouterr().out) == one


RAY_CHILD = """
import json, sys
from tests.test_executor import evaluate, fingerprint, SCENARIOS, STRATEGIES, SEEDS
from tools import cli, executor as ex
ray_ex = ex.RayExecutor(None, 2)          # a local Ray instance, in a loopback-only network namespace
print(json.dumps(fingerprint(evaluate(ray_ex))))
cli.main(["evaluate", "--scenarios", *SCENARIOS, "--strategies", *STRATEGIES[1:], "--seeds", str(SEEDS),
          "--json", "--quiet", "--ray"])  # the command, on the instance already running
from tools.cmd_evaluate_live import check_node
from tools.kernel.checkout import NodeHomes
checks = ray_ex.on_every_node(check_node, NodeHomes.parse(["/no/such/rcrs"]))
print(json.dumps([[node, getattr(r, "reason", r)] for node, r in checks]))
ray_ex.close()
"""


def test_ray_local_equals_the_serial_run_bit_for_bit(serial, capsys):
    try:
        import ray  # noqa: F401
    except ImportError:
        if os.environ.get("CI"):
            pytest.fail(f"CI must install the cluster extra ({ex.CLUSTER_EXTRA}) for the Ray test")
        pytest.skip(f"Ray is not installed ({ex.CLUSTER_EXTRA})")
    # In a child process: a local Ray start moves its process into a network namespace of its own.
    proc = subprocess.run([sys.executable, "-c", RAY_CHILD], cwd=REPO, capture_output=True, text=True,
                          timeout=300, env={**os.environ, "RAY_DEDUP_LOGS": "0"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    ray_rows, ray_cli, checks = [json.loads(line) for line in proc.stdout.strip().splitlines()[-3:]]
    assert ray_rows == serial
    # Every node checks its rcrs-server checkout before a kernel starts: here one node, and it has none.
    assert len(checks) == 1 and "/no/such/rcrs is not a directory" in checks[0][1]
    args = ["evaluate", "--scenarios", *SCENARIOS, "--strategies", *STRATEGIES[1:], "--seeds", str(SEEDS),
            "--json", "--quiet"]
    assert cli.main(args) == 0
    assert json.loads(capsys.readouterr().out) == ray_cli


# ---------------------------------------------------------------------------------------------------------
# Order, failures, a killed worker


def sleep_then(value: int, seconds: float) -> int:
    time.sleep(seconds)
    return value


def kill_myself(value: int, marker: str) -> int:
    """Dies (SIGKILL, as the OOM killer or `kill -9` would) the first time; returns `value` afterwards."""
    if not os.path.exists(marker):
        Path(marker).write_text("killed")
        os.kill(os.getpid(), signal.SIGKILL)
    return value


def boom(value: int) -> int:
    raise ValueError(f"bad case {value}")


def test_results_come_back_in_task_order_whatever_order_they_finish_in():
    tasks = [ex.Task(f"t{i}", sleep_then, (i, 0.3 if i == 0 else 0.0)) for i in range(5)]
    seen: list[int] = []
    pool = ex.ProcessPool(2)
    try:
        got = pool.run(tasks, lambda i, task, r: seen.append(i))
    finally:
        pool.close()
    assert got == [0, 1, 2, 3, 4]
    assert seen[-1] == 0, "the slow first task finishes last, yet its result stays first"
    assert ex.SerialExecutor().run(tasks) == got


def test_a_killed_worker_loses_only_its_task(tmp_path):
    marker = str(tmp_path / "killed")
    tasks = [ex.Task(f"t{i}", kill_myself if i == 2 else sleep_then, (i, marker) if i == 2 else (i, 0.05))
             for i in range(6)]
    pool = ex.ProcessPool(2)
    try:
        got = pool.run(tasks, stop_on_failure=True)  # a lost worker is not the task's fault: the run goes on
        assert isinstance(got[2], ex.TaskFailed) and got[2].lost
        assert "killed by signal 9" in got[2].reason
        assert [got[i] for i in (0, 1, 3, 4, 5)] == [0, 1, 3, 4, 5]
        # The pool replaced the dead worker; running the lost task again finishes it.
        assert pool.run([tasks[2]]) == [2]
    finally:
        pool.close()


def test_a_raising_task_fails_alone_or_stops_the_run():
    tasks = [ex.Task(f"t{i}", boom if i == 0 else sleep_then, (i,) if i == 0 else (i, 0.3)) for i in range(4)]
    for executor in (ex.SerialExecutor(), ex.ProcessPool(2)):
        try:
            got = executor.run(tasks)
            assert isinstance(got[0], ex.TaskFailed) and not got[0].lost
            assert got[0].reason == "ValueError: bad case 0" and "Traceback" in got[0].detail
            assert got[1:] == [1, 2, 3]
            stopped = executor.run(tasks, stop_on_failure=True)
            # The failure comes first; a task already running may finish, no new one starts.
            assert all(isinstance(r, ex.TaskNotRun) for r in stopped[2:]), "no new task starts after a failure"
            with pytest.raises(ex.TaskError, match="t0: ValueError: bad case 0"):
                ex.results_or_raise(stopped)
        finally:
            executor.close()


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_status_line_counts_done_running_failed_and_gives_an_eta():
    clock = FakeClock()
    out = io.StringIO()
    progress = ex.TaskProgress("evaluate", 6, StatusLine(True, out, every=0.0), clock=clock)
    tasks = [ex.Task(f"t{i}", sleep_then) for i in range(6)]
    progress.started(tasks[0])
    progress.started(tasks[1])
    assert progress.line() == "evaluate: 0/6 done, 2 running, 0 failed, ETA --"
    clock.t = 10.0
    progress.finished(tasks[0], 1, 10.0, "worker 1")
    progress.finished(tasks[1], ex.TaskFailed("t1", "boom"), 10.0, "worker 2")
    # One task finished in 10 s: four to go at that rate.
    assert progress.line() == "evaluate: 1/6 done, 0 running, 1 failed, ETA 40s"
    assert out.getvalue().splitlines()[-1] == progress.line()


def test_node_homes_name_one_checkout_per_node(tmp_path, monkeypatch):
    monkeypatch.delenv("RCRS_HOME", raising=False)
    homes = NodeHomes.parse(["/opt/rcrs", "gpu-7=/data/rcrs", "10.0.0.5=/srv/rcrs"])
    assert homes.here({"gpu-7"}) == Path("/data/rcrs")
    assert homes.here({"box", "10.0.0.5"}) == Path("/srv/rcrs")
    assert homes.here({"other"}) == Path("/opt/rcrs")
    nothing = NodeHomes.parse(["gpu-7=/data/rcrs"])
    with pytest.raises(NotABuiltCheckoutError, match="node other: pass --rcrs-home other=PATH"):
        nothing.here({"other"})
    monkeypatch.setenv("RCRS_HOME", str(tmp_path))
    assert nothing.here({"other"}) == tmp_path  # the node's own $RCRS_HOME
    with pytest.raises(NotABuiltCheckoutError, match="not an rcrs-server checkout"):
        nothing.check_here()


def test_parallel_live_runs_need_a_namespace_each(capsys):
    assert cli.main(["evaluate", "--live", "--rcrs-home", ".", "--workers", "2"]) == 2
    assert "--netns" in capsys.readouterr().err


def test_train_seeds_sweep_on_two_workers_writes_each_seeds_own_table(tmp_path, capsys):
    from agent.decision.qtable import QTable

    common = ["train", "--lessons", "1", "--max-episodes", "6", "--quiet"]
    assert cli.main([*common, "--seeds", "3-4", "--workers", "2", "--out", str(tmp_path / "q.npz"),
                     "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert [r["seed"] for r in report["seeds"]] == [3, 4]
    assert report["summary"]["lessons"][0]["lesson"] == 1
    assert cli.main([*common, "--seed", "4", "--out", str(tmp_path / "alone.npz")]) == 0
    swept, alone = QTable.load(tmp_path / "q-seed4.npz"), QTable.load(tmp_path / "alone.npz")
    np.testing.assert_array_equal(swept.values, alone.values)
    np.testing.assert_array_equal(swept.visits, alone.visits)
    assert not np.array_equal(QTable.load(tmp_path / "q-seed3.npz").values, swept.values)
    assert cli.main([*common, "--seeds", "4-2"]) == 2
    assert "--seeds" in capsys.readouterr().err


def test_cases_done_by_an_earlier_run_are_not_played_again(serial):
    from tools.cmd_evaluate import default_qtable

    table = cli.load_qtable(default_qtable())
    first = evaluate()
    seen: list = []

    def finished(ref: evaluation.CaseRef):
        # Pretend an earlier run finished case 1 of every scenario.
        if ref.index != 1:
            return None
        return [o for o in first.outcomes if o.scenario == ref.scenario][len(STRATEGIES):2 * len(STRATEGIES)]

    again = evaluation.evaluate(table, SCENARIOS, seeds=SEEDS, strategies=STRATEGIES, finished=finished,
                                on_case=lambda ref, outcomes: seen.append((ref.scenario, ref.index)))
    assert fingerprint(again) == serial
    assert sorted(seen) == sorted((sc, k) for sc in SCENARIOS for k in range(SEEDS) if k != 1)
