"""Independent runs at once: one executor interface, run serially, on a local process pool, or on Ray.

Evaluation cases, live kernel runs, experiment seeds and training seeds are all independent units of work.
A command turns them into `Task`s (a module-level function and its arguments, so a task can be sent to
another process or machine) and hands them to an executor:

- `SerialExecutor` — one after another in this process (the default, today's behaviour);
- `ProcessPool` — ``--workers N`` local worker processes;
- `RayExecutor` — ``--ray [ADDRESS]``: a Ray cluster (the optional extra ``firebrigade[cluster]``); without
  an address a local Ray instance is started inside a loopback-only network namespace, so none of its
  servers can be reached from outside this machine.

Every executor returns the results in the order of the tasks, whatever order they finish in, and a task
computes the same thing wherever it runs, so a parallel run equals the serial one (bit for bit for sim_lite
work). A task that raises, or whose worker dies, becomes a `TaskFailed` in its slot and costs only itself:
the other results come back, and `on_done` has already seen each of them (commands append finished runs to
their resumable files there). With ``stop_on_failure`` no new task starts after a task raised (tasks already
running finish): a broken set-up is reported after one failure instead of once per task. A task lost with
its worker does not stop the run: a new worker takes the next task.

`TaskProgress` keeps the one status line (done, running, failed, ETA) and writes one log line per finished
task (logger ``tools.executor``; ``--task-log FILE`` sends them to a file).
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing as mp
import os
import signal
import socket
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import wait as wait_for
from pathlib import Path
from typing import Any, Protocol

from tools.progress import StatusLine

log = logging.getLogger(__name__)

CLUSTER_EXTRA = "pip install 'firebrigade[cluster]'"


class ExecutorError(Exception):
    """The executor itself cannot run (no Ray installed, a cluster that cannot be reached): one clear line."""


class TaskError(Exception):
    """A task failed; the message names it and the cause."""


@dataclass(frozen=True)
class Task:
    """One unit of work: ``fn(*args)``. `fn` must be a module-level function (it travels by name)."""

    key: str  # what the task is, for progress and log lines ("test-3fires case 4")
    fn: Callable[..., Any]
    args: tuple = ()
    isolate: bool = False  # on Ray: run in a fresh child process of the worker (live kernels; see RayExecutor)


@dataclass
class TaskFailed:
    """The slot of a task that did not finish: it raised, or its worker died."""

    key: str
    reason: str
    detail: str = ""  # a traceback, when there is one
    lost: bool = False  # its worker or node died under it (not the task's own fault)
    exception: BaseException | None = field(default=None, repr=False)  # in-process runs only


@dataclass
class TaskNotRun:
    """The slot of a task never started because an earlier one failed (``stop_on_failure``)."""

    key: str


Result = Any
OnDone = Callable[[int, Task, Result], None]  # (index in the task list, task, result or TaskFailed)


def failures(results: Sequence[Result]) -> list[TaskFailed]:
    return [r for r in results if isinstance(r, TaskFailed)]


def unfinished(results: Sequence[Result]) -> int:
    return sum(isinstance(r, TaskFailed | TaskNotRun) for r in results)


def results_or_raise(results: Sequence[Result]) -> list[Result]:
    """The results when every task finished; otherwise `TaskError` naming the first failure."""
    failed = failures(results)
    if failed:
        first = failed[0]
        more = f" ({len(failed)} tasks failed)" if len(failed) > 1 else ""
        raise TaskError(f"{first.key}: {first.reason}{more}") from first.exception
    if unfinished(results):
        raise TaskError(f"{unfinished(results)} tasks did not run")
    return list(results)


class Executor(Protocol):
    name: str
    workers: int

    def run(self, tasks: Sequence[Task], on_done: OnDone | None = None, *,
            stop_on_failure: bool = False) -> list[Result]: ...

    def close(self) -> None: ...


# ---------------------------------------------------------------------------------------------------------
# Progress across workers


def format_duration(seconds: float) -> str:
    s = int(round(seconds))
    if s < 60:
        return f"{s}s"
    m, s = divmod(s, 60)
    if m < 60:
        return f"{m}m{s:02d}s"
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m"


class TaskProgress:
    """Done / running / failed counts and an ETA on one status line; one log line per finished task.

    The ETA is the remaining tasks at the throughput seen so far (tasks finished per second of this run),
    so it already counts how many run at once.
    """

    def __init__(self, label: str, total: int, status: StatusLine | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.label = label
        self.total = total
        self.status = status
        self.clock = clock
        self.start = clock()
        self.done = 0
        self.failed = 0
        self.running = 0
        self.skipped = 0  # already finished in an earlier run (resume): no time spent now

    def eta(self) -> str:
        remaining = self.total - self.done - self.failed - self.skipped
        if remaining <= 0:
            return "0s"
        if self.done == 0:
            return "--"
        rate = self.done / max(1e-9, self.clock() - self.start)
        return format_duration(remaining / rate)

    def line(self) -> str:
        finished = self.done + self.skipped
        return (f"{self.label}: {finished}/{self.total} done, {self.running} running, {self.failed} failed, "
                f"ETA {self.eta()}")

    def show(self, force: bool = False) -> None:
        if self.status is not None:
            self._shown = self.line()
            self.status.show(self._shown, force=force)

    def started(self, task: Task) -> None:
        self.running += 1
        self.show()

    def finished(self, task: Task, result: Result, wall: float, where: str) -> None:
        self.running = max(0, self.running - 1)
        if isinstance(result, TaskFailed):
            self.failed += 1
            log.warning("task %s failed after %.1f s on %s: %s", task.key, wall, where, result.reason)
        else:
            self.done += 1
            log.info("task %s done in %.1f s on %s", task.key, wall, where)
        finished = self.done + self.failed + self.skipped
        self.show(force=finished == self.total or isinstance(result, TaskFailed))

    def end(self) -> None:
        if self.status is not None:
            line = self.line()
            self.status.end(None if line == getattr(self, "_shown", None) else line)


# ---------------------------------------------------------------------------------------------------------
# Running one task, wherever


def _call(task: Task) -> tuple[bool, Any, str]:
    """(ok, result or reason, traceback) of one task; KeyboardInterrupt and SystemExit pass through."""
    try:
        return True, task.fn(*task.args), ""
    except Exception as exc:  # a task's failure is data for the caller, not the end of the run
        return False, f"{type(exc).__name__}: {exc}", traceback.format_exc()


def _here() -> str:
    return f"{socket.gethostname()} pid {os.getpid()}"


class SerialExecutor:
    """One task after another in this process."""

    name = "serial"
    workers = 1

    def __init__(self, progress: TaskProgress | None = None) -> None:
        self.progress = progress

    def run(self, tasks: Sequence[Task], on_done: OnDone | None = None, *,
            stop_on_failure: bool = False) -> list[Result]:
        results: list[Result] = [TaskNotRun(t.key) for t in tasks]
        for i, task in enumerate(tasks):
            if self.progress is not None:
                self.progress.started(task)
            t0 = time.monotonic()
            try:
                result = task.fn(*task.args)
            except Exception as exc:
                result = TaskFailed(task.key, f"{type(exc).__name__}: {exc}", traceback.format_exc(), exception=exc)
            results[i] = result
            _finish(self.progress, on_done, i, task, result, time.monotonic() - t0, _here())
            if stop_on_failure and isinstance(result, TaskFailed):
                break
        return results

    def close(self) -> None:
        pass


def _finish(progress: TaskProgress | None, on_done: OnDone | None, i: int, task: Task, result: Result,
            wall: float, where: str) -> None:
    if progress is not None:
        progress.finished(task, result, wall, where)
    if on_done is not None:
        on_done(i, task, result)


# ---------------------------------------------------------------------------------------------------------
# A local process pool that survives the death of a worker


def _terminate_as_interrupt(signum, frame) -> None:  # noqa: ARG001
    raise KeyboardInterrupt


def _term_with_parent() -> None:
    """Linux: SIGTERM this worker when its parent dies, however it dies (a killed run leaves no orphans)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker_main(conn, own_session: bool = False) -> None:  # noqa: ANN001 - a multiprocessing Connection
    """A pool worker: receive (index, task), send (index, ok, result or reason, traceback, wall) back."""
    if own_session:
        os.setsid()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent decides
    signal.signal(signal.SIGTERM, _terminate_as_interrupt)  # so `with` blocks (a kernel) clean up
    _term_with_parent()
    try:
        while True:
            try:
                msg = conn.recv()
            except EOFError:
                return
            if msg is None:
                return
            index, task = msg
            t0 = time.monotonic()
            ok, value, tb = _call(task)
            wall = time.monotonic() - t0
            try:
                conn.send((index, ok, value, tb, wall))
            except Exception as exc:  # e.g. a result that does not pickle: the task failed, the worker lives
                conn.send((index, False, f"result not sendable: {type(exc).__name__}: {exc}", "", wall))
    except KeyboardInterrupt:
        return


@dataclass
class _Worker:
    number: int
    process: Any
    conn: Any
    index: int | None = None  # the task it runs
    started: float = 0.0

    @property
    def where(self) -> str:
        return f"worker {self.number} (pid {self.process.pid})"


def default_context() -> str:
    """fork where the platform has it: workers inherit what the parent has loaded (maps, the paper city)
    instead of rebuilding it, and functions defined in test modules need not be importable by name."""
    return "fork" if "fork" in mp.get_all_start_methods() else "spawn"


class ProcessPool:
    """`workers` local processes, one task each at a time. A worker that dies (killed, out of memory) fails
    only the task it ran; a new worker takes its place for the tasks still to run."""

    name = "pool"

    def __init__(self, workers: int, progress: TaskProgress | None = None, context: str | None = None,
                 own_session: bool = False) -> None:
        """`own_session`: each worker in a session of its own. Linux's scheduler (autogroup) shares the CPU
        between sessions, so on a busy machine N workers of one session get one session's share; only
        `bench parallel --own-sessions` uses this, to measure the pool itself on a shared machine."""
        if workers < 1:
            raise ValueError(f"a pool needs at least one worker, got {workers}")
        self.workers = workers
        self.own_session = own_session
        self.progress = progress
        self.ctx = mp.get_context(context or default_context())
        self._pool: list[_Worker] = []
        self._spawned = 0

    def _spawn(self) -> _Worker:
        parent, child = self.ctx.Pipe()
        p = self.ctx.Process(target=_worker_main, args=(child, self.own_session), daemon=True,
                             name=f"firebrigade-worker-{self._spawned + 1}")
        p.start()
        child.close()
        self._spawned += 1
        return _Worker(self._spawned, p, parent)

    def run(self, tasks: Sequence[Task], on_done: OnDone | None = None, *,
            stop_on_failure: bool = False) -> list[Result]:
        results: list[Result] = [TaskNotRun(t.key) for t in tasks]
        queue = deque(range(len(tasks)))
        stopping = False
        try:
            while self._pool.__len__() < min(self.workers, len(tasks)):
                self._pool.append(self._spawn())
            while True:
                for w in self._pool:
                    if w.index is None and queue and not stopping:
                        if not w.process.is_alive():  # died while idle
                            self._replace(w)
                        w.index = queue.popleft()
                        w.started = time.monotonic()
                        w.conn.send((w.index, tasks[w.index]))
                        if self.progress is not None:
                            self.progress.started(tasks[w.index])
                busy = [w for w in self._pool if w.index is not None]
                if not busy:
                    break
                ready = set(wait_for([w.conn for w in busy] + [w.process.sentinel for w in busy]))
                for w in busy:
                    where = w.where  # before a dead worker is replaced
                    if w.conn in ready or (w.process.sentinel in ready and w.conn.poll()):
                        try:
                            index, ok, value, tb, wall = w.conn.recv()
                        except (EOFError, OSError):
                            index, ok, value, tb, wall = w.index, None, None, "", time.monotonic() - w.started
                        if ok is None:  # the pipe broke under the message: the worker is gone
                            result: Result = TaskFailed(tasks[index].key, self._death(w), lost=True)
                            self._replace(w)
                        else:
                            result = value if ok else TaskFailed(tasks[index].key, value, tb)
                        w.index = None
                    elif w.process.sentinel in ready:
                        index, wall = w.index, time.monotonic() - w.started
                        result = TaskFailed(tasks[index].key, self._death(w), lost=True)
                        self._replace(w)
                        w.index = None
                    else:
                        continue
                    results[index] = result
                    _finish(self.progress, on_done, index, tasks[index], result, wall, where)
                    if stop_on_failure and isinstance(result, TaskFailed) and not result.lost:
                        stopping = True
        except BaseException:
            self.close(force=True)
            raise
        return results

    @staticmethod
    def _death(w: _Worker) -> str:
        w.process.join(timeout=5)
        code = w.process.exitcode
        how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit code {code}"
        return f"{w.where} died ({how})"

    def _replace(self, w: _Worker) -> None:
        """Swap a dead worker's process for a new one, in place (so `w` stays in the pool list)."""
        w.conn.close()
        fresh = self._spawn()
        w.number, w.process, w.conn = fresh.number, fresh.process, fresh.conn

    def close(self, force: bool = False) -> None:
        for w in self._pool:
            try:
                if not force:
                    w.conn.send(None)
            except (OSError, BrokenPipeError):
                pass
        for w in self._pool:
            if force and w.process.is_alive():
                w.process.terminate()  # SIGTERM: a worker's running kernel is stopped by its `with` block
            w.process.join(timeout=30 if force else 10)
            if w.process.is_alive():
                w.process.kill()
                w.process.join(timeout=5)
            w.conn.close()
        self._pool.clear()


# ---------------------------------------------------------------------------------------------------------
# Ray


def _ray_call(task: Task) -> tuple[bool, Any, str, float, str, bool]:
    """What runs in a Ray worker: the task (in a fresh child process when `task.isolate`), and where."""
    import ray

    node = ray.util.get_node_ip_address()
    os.environ["FIREBRIGADE_NODE_ADDRESS"] = node  # tools.kernel.checkout.node_names, in an isolated child too
    where = f"{node} pid {os.getpid()}"
    t0 = time.monotonic()
    if task.isolate:
        # A fresh single-threaded process: it may enter its own network namespace (a Ray worker has threads,
        # and the namespace of one Ray worker would be shared by every task it runs).
        pool = ProcessPool(1, context="spawn")
        try:
            (result,) = pool.run([Task(task.key, task.fn, task.args)])
        finally:
            pool.close()
        if isinstance(result, TaskFailed):
            return False, result.reason, result.detail, time.monotonic() - t0, where, result.lost
        return True, result, "", time.monotonic() - t0, where, False
    ok, value, tb = _call(task)
    return ok, value, tb, time.monotonic() - t0, where, False


def _import_ray():  # noqa: ANN202 - the ray module
    try:
        import ray
    except ImportError:
        raise ExecutorError(f"--ray needs Ray, the optional cluster extra: {CLUSTER_EXTRA}") from None
    return ray


class RayExecutor:
    """Tasks on Ray, at most `workers` at a time (default: every CPU of the cluster).

    ``address=None`` starts a local Ray instance, first moving this process into a loopback-only network
    namespace (`tools.kernel.netns`): Ray's servers listen on every interface of the namespace, which then
    has only ``lo``. With an address (``HOST:PORT`` of a running head, or ``auto``) this process joins that
    cluster; every node must have firebrigade installed (same version) in the Python that runs Ray.
    """

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None,
                 progress: TaskProgress | None = None, cpus_per_task: float = 1.0) -> None:
        ray = _import_ray()
        self.ray = ray
        self.progress = progress
        self.cpus_per_task = float(cpus_per_task)
        self.address = address
        self._started = False
        if not ray.is_initialized():
            # Ray's own start-up notices are not this command's output (errors still show).
            logging.getLogger("ray").setLevel(logging.ERROR)
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                      "configure_logging": False}
            if address is None:
                from tools.kernel.errors import NetnsError
                from tools.kernel.netns import enter_loopback_namespace

                try:
                    enter_loopback_namespace()
                except NetnsError as exc:
                    raise ExecutorError(f"--ray without an address starts Ray in a loopback-only network "
                                        f"namespace, which failed: {exc}; start a cluster (`ray start --head`) "
                                        "and pass --ray ADDRESS") from None
                kwargs["num_cpus"] = workers or os.cpu_count() or 1
            else:
                kwargs["address"] = address
            try:
                ray.init(**kwargs)
            except Exception as exc:  # Ray raises ConnectionError, RuntimeError, ValueError …
                where = f"the Ray cluster at {address}" if address else "a local Ray instance"
                raise ExecutorError(f"could not start or join {where}: {type(exc).__name__}: {exc}") from None
            self._started = True
        cpus = float(ray.cluster_resources().get("CPU", 1.0))
        self.workers = max(1, int(workers or cpus // self.cpus_per_task or 1))
        self._remote = ray.remote(max_retries=0, num_cpus=self.cpus_per_task)(_ray_call)

    def nodes(self) -> list[dict]:
        return [n for n in self.ray.nodes() if n.get("Alive")]

    def on_every_node(self, fn: Callable[..., Any], *args: Any) -> list[tuple[str, Any]]:
        """``fn(*args)`` once on every live node: (node address, result or TaskFailed) per node."""
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        probe = self.ray.remote(max_retries=0, num_cpus=0)(_ray_call)
        nodes = self.nodes()
        refs = [probe.options(scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False))
                .remote(Task("node check", fn, args)) for n in nodes]
        out = []
        for n, ref in zip(nodes, refs, strict=True):
            try:
                ok, value, tb, _, _, _ = self.ray.get(ref)
                out.append((n.get("NodeManagerAddress", "?"), value if ok else TaskFailed("node check", value, tb)))
            except self.ray.exceptions.RayError as exc:
                out.append((n.get("NodeManagerAddress", "?"), TaskFailed("node check", _first_line(exc))))
        return out

    def run(self, tasks: Sequence[Task], on_done: OnDone | None = None, *,
            stop_on_failure: bool = False) -> list[Result]:
        ray = self.ray
        results: list[Result] = [TaskNotRun(t.key) for t in tasks]
        queue = deque(range(len(tasks)))
        in_flight: dict[Any, tuple[int, float]] = {}
        stopping = False
        try:
            while queue or in_flight:
                while queue and not stopping and len(in_flight) < self.workers:
                    i = queue.popleft()
                    in_flight[self._remote.remote(tasks[i])] = (i, time.monotonic())
                    if self.progress is not None:
                        self.progress.started(tasks[i])
                if not in_flight:
                    break
                ready, _ = ray.wait(list(in_flight), num_returns=1)
                for ref in ready:
                    i, t0 = in_flight.pop(ref)
                    try:
                        ok, value, tb, wall, where, lost = ray.get(ref)
                        result: Result = value if ok else TaskFailed(tasks[i].key, value, tb, lost=lost)
                    except ray.exceptions.RayError as exc:  # the worker or its node died: this task only
                        wall, where = time.monotonic() - t0, "ray"
                        result = TaskFailed(tasks[i].key, f"Ray worker lost: {_first_line(exc)}", lost=True)
                    results[i] = result
                    _finish(self.progress, on_done, i, tasks[i], result, wall, where)
                    if stop_on_failure and isinstance(result, TaskFailed) and not result.lost:
                        stopping = True
        except BaseException:
            for ref in in_flight:
                ray.cancel(ref, force=True)
            raise
        return results

    def close(self) -> None:
        if self._started and self.ray.is_initialized():
            self.ray.shutdown()
            self._started = False


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


# ---------------------------------------------------------------------------------------------------------
# The command-line side: one set of flags for every command that runs independent tasks


def add_executor_arguments(p: argparse.ArgumentParser, *, what: str = "tasks") -> None:
    g = p.add_argument_group("running in parallel")
    x = g.add_mutually_exclusive_group()
    x.add_argument("--workers", type=int, default=1, metavar="N",
                   help=f"run {what} on N local worker processes (default 1: one after another)")
    x.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help=f"run {what} on Ray ({CLUSTER_EXTRA}); without ADDRESS start a local Ray instance, "
                        "with one (HOST:PORT of `ray start --head`, or 'auto') join that cluster")
    g.add_argument("--task-log", type=Path, metavar="FILE",
                   help="append one line per finished task (where it ran, how long it took) to FILE")


def executor_from(args: argparse.Namespace, progress: TaskProgress | None = None, *,
                  cpus_per_task: float = 1.0) -> Executor:
    """The executor the flags of `add_executor_arguments` ask for; bad flags are `ExecutorError`s."""
    if getattr(args, "task_log", None) is not None:
        handler = logging.FileHandler(args.task_log, encoding="utf-8")
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)
    workers = getattr(args, "workers", 1)
    if workers < 1:
        raise ExecutorError(f"--workers must be ≥ 1, got {workers}")
    ray_address = getattr(args, "ray", None)
    if ray_address is not None:
        return RayExecutor(ray_address or None, None, progress, cpus_per_task)
    if workers == 1:
        return SerialExecutor(progress)
    return ProcessPool(workers, progress)
