"""The batch engine: run units of work on Dask (a LocalCluster, an existing cluster) or in
this process, and report each unit's outcome as it finishes.

A :class:`Unit` is one input's work: a few *parts* (module-level functions and their
arguments, which pickle by reference: paths and plain settings, never a user's data) and a
*final* step that receives the parts' results, in order.  On Dask the parts are tasks that
may run on different workers; the final step depends on them.  Every function runs
unchanged in either mode, so results do not depend on where they ran.

Failures:

* a part or final step that **raises** fails its unit (the exception is kept, the other
  units go on); ``retries`` re-runs a raising task that many times (Dask's ``retries``;
  default 0: humocap's errors are deterministic);
* a **killed worker**'s tasks are rescheduled by the scheduler; a task that was running on
  ``allowed_failures + 1`` workers that died is failed with Dask's ``KilledWorker`` (the
  scheduler's ``distributed.scheduler.allowed-failures``; :func:`local_client` sets it for
  the clusters it starts), so an input that keeps killing workers fails alone.

Clusters (:func:`open_client`): an existing one by address (``scheduler=`` or the
``DASK_SCHEDULER_ADDRESS`` variable), else a :class:`distributed.LocalCluster` of one
single-threaded worker process per usable CPU (``workers=`` sets the count), listening and
serving its dashboard on 127.0.0.1 only.
"""

from __future__ import annotations

import contextlib
import copy
import importlib.util
import logging
import os
import secrets
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..errors import HumocapError

__all__ = ["ALLOWED_FAILURES", "Outcome", "TaskFailed", "Unit", "dashboard_link", "execute", "local_client",
           "open_client", "usable_cpus"]

#: Workers that may die under one task before it is failed (Dask's default is 3 too).
ALLOWED_FAILURES = 3

Part = tuple[Callable[..., Any], tuple]


@dataclass(frozen=True)
class Unit:
    """One input's work: ``parts`` (function, args) and ``final`` (function, args), called
    as ``final(*args, [part results in order])``.  ``name`` shows in Dask's dashboard;
    ``size`` (the bytes of its input, or any measure of its work) orders the work on Dask:
    the units whose parts are the largest first (:func:`execute`)."""

    name: str
    parts: tuple[Part, ...]
    final: Part
    size: float = 0.0


@dataclass
class Outcome:
    """What became of a unit: its ``value`` (the final step's return) or its ``error``
    (the exception, as text with its type), and the wall seconds from submission."""

    unit: Unit
    value: Any = None
    error: str | None = None
    seconds: float = 0.0
    killed: bool = False
    exception: BaseException | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return self.error is None


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return max(1, os.cpu_count() or 1)


def _describe(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class TaskFailed(HumocapError):
    """A task's exception that cannot cross between processes as itself (its text kept)."""


def _portable(exc: Exception) -> Exception:
    """``exc`` if it can be rebuilt from its reduction, as Dask rebuilds it on the client
    (``copy.copy`` takes that same path), else a TaskFailed with its text."""
    try:
        back = copy.copy(exc)
    except Exception:
        return TaskFailed(_describe(exc))
    return exc if type(back) is type(exc) else TaskFailed(_describe(exc))


def _part(fn: Callable, *args: Any) -> Any:
    """A part on a worker: ``fn(*args)``; its exception made portable."""
    try:
        return fn(*args)
    except Exception as exc:
        raise _portable(exc) from None


def _whole(fn: Callable | None, args: tuple, final: Callable, final_args: tuple) -> Any:
    """A unit of one part (``fn``; None: no part) as one task: the part, then the final
    step (one round trip)."""
    return _finish(final, final_args, *([] if fn is None else [_part(fn, *args)]))


def _finish(final: Callable, args: tuple, *results: Any) -> Any:
    """A unit's final step on a worker: the parts' results as one list."""
    try:
        return final(*args, list(results))
    except Exception as exc:
        raise _portable(exc) from None


# ----------------------------------------------------------------------------- clusters
def _set_by_user(key: str) -> bool:
    """Whether ``dask.config`` holds another value for ``key`` than Dask's own default."""
    import dask
    packaged = dask.config.merge(*dask.config.defaults)
    return dask.config.get(key, None) != dask.config.get(key, None, config=packaged)


def local_client(workers: int | None = None, *, allowed_failures: int = ALLOWED_FAILURES,
                 silence_logs: int = logging.ERROR, preload: Sequence[str] = (), tuned: bool = True,
                 threads: int = 1):
    """A :class:`distributed.Client` on a new LocalCluster on 127.0.0.1, over TLS with
    temporary keys (its dashboard, read-only, on a free port of 127.0.0.1): ``workers``
    single-threaded processes (default: one per usable CPU), each task sent to a worker only
    when it has a free thread (so that a worker's death touches only the task it was
    running).  ``preload``: modules every worker imports as it starts (and a worker the
    nanny starts again after a crash), before it takes a task.  ``threads`` per worker: 1,
    unless to compare (the study's tasks hold the GIL most of the time: two threads in one
    process do not run them faster, measured; and a worker's death would touch both).  Close the client and its
    cluster with ``client.close(); client.cluster.close()`` or use :func:`open_client`.

    Two of Dask's defaults are changed, for speed, measured (``benchmarks/RESULTS.md``,
    batch section): the nanny does not set ``MALLOC_TRIM_THRESHOLD_`` in its workers'
    environment (any such setting turns off glibc's dynamic mmap threshold, so every numpy
    temporary over 128 kB becomes a fresh mmap: page faults and zeroing, +25 to 35 % CPU on
    the study's tasks), and the workers' statistical profiler (a thread that takes the GIL
    every 10 ms) is off; ``dask.config`` settings of the caller's win over both, and
    ``tuned=False`` keeps Dask's defaults (to compare)."""
    import dask
    from distributed import Client, LocalCluster

    n = usable_cpus() if workers is None else int(workers)
    if n < 1:
        raise HumocapError(f"workers: expected at least 1, got {workers!r}")
    defaults = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                "distributed.worker.profile.enabled": False}
    settings = {"distributed.scheduler.allowed-failures": int(allowed_failures),
                "distributed.scheduler.worker-saturation": 1.0,
                "distributed.worker.preload": [*dask.config.get("distributed.worker.preload", []),
                                               *preload]}
    ours = {k: v for k, v in defaults.items() if tuned and not _set_by_user(k)}
    with dask.config.set(ours), dask.config.set(settings):
        # security=True: TLS with keys made for this cluster alone, held by this process
        # and its workers; anyone else on the machine is refused (the scheduler runs any
        # function it is sent, so a plain 127.0.0.1 port would let every local user run code)
        cluster = LocalCluster(n_workers=n, threads_per_worker=int(threads), processes=True, host="127.0.0.1",
                               dashboard_address="127.0.0.1:0", silence_logs=silence_logs,
                               security=True)
        try:
            return Client(cluster)
        except BaseException:
            cluster.close()
            raise


@contextlib.contextmanager
def open_client(client=None, *, workers: int | None = None, scheduler: str | None = None,
                serial: bool = False, preload: Sequence[str] = ()) -> Iterator[Any]:
    """The client to run on, closed at the end if opened here: ``client`` itself; None with
    ``serial``; a client of the cluster at ``scheduler`` (or ``$DASK_SCHEDULER_ADDRESS``);
    else a new :func:`local_client` of ``workers`` processes that import ``preload``."""
    if serial or client is not None:
        yield None if serial else client
        return
    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if address:
        from distributed import Client
        try:
            c = Client(address, timeout="20s")
        except OSError as exc:
            raise HumocapError(f"--scheduler {address}: no Dask scheduler answers there ({exc})") from exc
        try:
            yield c
        finally:
            c.close()
        return
    c = local_client(workers, preload=preload)
    try:
        yield c
    finally:
        cluster = c.cluster
        c.close()
        cluster.close()


def dashboard_link(client) -> str | None:
    """The dashboard's address, or None when it cannot be served (no bokeh installed, or
    an in-process run)."""
    if client is None or importlib.util.find_spec("bokeh") is None:
        return None
    try:
        return client.dashboard_link
    except Exception:  # pragma: no cover - a scheduler without a dashboard
        return None


# ----------------------------------------------------------------------------- running
def _run_serial(units: Sequence[Unit], on_done: Callable[[Outcome], None] | None) -> list[Outcome]:
    out = []
    for unit in units:
        t0 = time.perf_counter()
        try:
            results = [fn(*args) for fn, args in unit.parts]
            outcome = Outcome(unit, _finish(unit.final[0], unit.final[1], *results))
        except Exception as exc:
            outcome = Outcome(unit, error=_describe(exc), exception=exc)
        outcome.seconds = time.perf_counter() - t0
        out.append(outcome)
        if on_done:
            on_done(outcome)
    return out


class _Threads:
    """The cluster's thread count, asked of the scheduler at most once every ``every``
    seconds (a round trip each time; workers come and go, but not every few ms)."""

    def __init__(self, client, every: float = 1.0):
        self.client, self.every, self.at, self.n = client, every, -float("inf"), 1

    def __call__(self) -> int:
        now = time.monotonic()
        if now - self.at >= self.every:
            try:
                self.n = max(1, sum(self.client.nthreads().values()))
            except Exception:  # pragma: no cover - a scheduler that does not answer now
                pass
            self.at = now
        return self.n


def _run_dask(client, units: Sequence[Unit], on_done: Callable[[Outcome], None] | None,
              retries: int) -> list[Outcome]:
    """Tasks are handed to the scheduler one per free thread of the cluster, in the units'
    order and each unit's parts in order, the next one as soon as one finishes: so a worker
    holds only the task it runs (Dask counts a worker's death against every task assigned
    to it, queued or running, and fails a task after ``allowed-failures`` deaths: a queue
    on a worker would make an input that kills workers fail its neighbours too), and the
    workers are kept busy to the end, list-scheduled longest first (:func:`execute`'s
    order).  A unit of one part (or none) is one task (the part, then its final step); a
    unit of several has a task per part and a final task that depends on them, submitted
    with its last part (it takes no slot: it only assembles the parts' results and writes
    them)."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    token = secrets.token_hex(4)
    tasks = iter([(i, k) for i, u in enumerate(units) for k in range(max(1, len(u.parts)))])
    finals: dict[Any, int] = {}                     # a unit's last future -> the unit
    parts: dict[int, list] = {}                     # the parts' futures of units not done
    started: list[float] = [0.0] * len(units)
    threads = _Threads(client)
    running = as_completed(loop=client.loop)
    in_flight = 0

    def submit(i: int, k: int) -> None:
        unit = units[i]
        if k == 0:
            started[i] = time.perf_counter()
        key = f"{unit.name}-{token}"
        if len(unit.parts) <= 1:
            fn, args = unit.parts[0] if unit.parts else (None, ())
            fut = client.submit(_whole, fn, args, unit.final[0], unit.final[1], key=key, retries=retries,
                                pure=False)
            finals[fut] = i
        else:
            fn, args = unit.parts[k]
            fut = client.submit(_part, fn, *args, key=f"{unit.name}-part{k}-{token}", retries=retries,
                                pure=False)
            parts.setdefault(i, []).append(fut)
            if k == len(unit.parts) - 1:
                last = client.submit(_finish, unit.final[0], unit.final[1], *parts[i], key=key,
                                     retries=retries, pure=False)
                finals[last] = i
                running.add(last)
        running.add(fut)

    def refill() -> None:
        nonlocal in_flight
        for _, (i, k) in zip(range(max(0, threads() - in_flight)), tasks):
            submit(i, k)
            in_flight += 1

    refill()
    out: list[Outcome | None] = [None] * len(units)
    for fut in running:
        i = finals.pop(fut, None)
        if i is None or len(units[i].parts) <= 1:   # a part (or a whole unit) frees its slot
            in_flight -= 1
        if i is None:                               # held until its final step is done
            refill()
            continue
        unit = units[i]
        try:
            outcome = Outcome(unit, fut.result())
        except KilledWorker as exc:
            outcome = Outcome(unit, error=f"killed the worker that ran it every time ({exc})",
                              killed=True, exception=exc)
        except Exception as exc:
            outcome = Outcome(unit, error=_describe(exc), exception=exc)
        outcome.seconds = time.perf_counter() - started[i]
        out[i] = outcome
        for f in [fut, *parts.pop(i, [])]:
            f.release()
        refill()
        if on_done:
            on_done(outcome)
    return [o for o in out if o is not None]


def execute(units: Sequence[Unit], client=None, *, on_done: Callable[[Outcome], None] | None = None,
            retries: int = 0) -> list[Outcome]:
    """Run every unit; their outcomes in the units' order.

    ``client`` None runs them here, one after another, in their order; a
    :class:`distributed.Client` runs them on its cluster, the units whose parts are the
    largest (:attr:`Unit.size` over the number of parts) first, so that the cluster is
    left with small tasks at the end and its workers finish together.  ``on_done`` is
    called with each :class:`Outcome` as its unit finishes (in this thread)."""
    units = list(units)
    if not units:
        return []
    if client is None:
        return _run_serial(units, on_done)
    order = sorted(range(len(units)), key=lambda i: -units[i].size / max(1, len(units[i].parts)))
    outcomes = _run_dask(client, [units[i] for i in order], on_done, int(retries))
    by_unit = {id(o.unit): o for o in outcomes}
    return [by_unit[id(u)] for u in units if id(u) in by_unit]
