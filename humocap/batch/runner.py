"""``humocap.batch.run``: one job over many inputs into a folder, resumable, with progress,
a summary and a manifest.

Each input's result is one file in ``out``, ``STEM.DIGEST.SUFFIX``, where DIGEST is the
first 16 hex digits of a SHA-256 over the job's name, humocap's version, the job's
parameters (canonical JSON) and the content of the input's files (:attr:`Job.sources`).
A result that exists is done: a rerun skips it (``force=True`` redoes it), so a batch that
crashed redoes only what it had not finished (each file is written atomically, so it is
either whole or absent).  A task that raises fails its input alone: the batch goes on and
the failures are listed at the end, with their inputs and errors.

At the end ``JOB.manifest.json`` in ``out`` lists every input with its status (done,
skipped, failed), output, seconds and error, and the job's own outputs (the study's
report); :meth:`BatchResult.summary` is the table printed.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import HumocapError
from ..io.files import atomic_write_text
from .engine import Outcome, Unit, dashboard_link, execute, open_client
from .jobs import Job, get, stem

__all__ = ["BatchResult", "Item", "digest", "expand_inputs", "run"]

MANIFEST_FORMAT = "humocap-batch-manifest"


@dataclass
class Item:
    """One input of a batch: its ``status`` ("done", "skipped" or "failed"), its output
    (a name in the batch's folder; None if it failed before one was named), the seconds
    it took, its error and the job's summary of it."""

    input: str
    output: str | None
    status: str = "pending"
    seconds: float = 0.0
    error: str | None = None
    summary: dict | None = None


@dataclass
class BatchResult:
    """What :func:`run` did."""

    job: str
    out: Path
    items: list[Item]
    seconds: float = 0.0
    workers: int = 1
    dashboard: str | None = None
    outputs: list[Path] = field(default_factory=list)
    manifest: Path | None = None

    def _count(self, status: str) -> int:
        return sum(i.status == status for i in self.items)

    @property
    def done(self) -> int:
        return self._count("done")

    @property
    def skipped(self) -> int:
        return self._count("skipped")

    @property
    def failed(self) -> list[Item]:
        return [i for i in self.items if i.status == "failed"]

    @property
    def ok(self) -> bool:
        return not self.failed

    def summary(self) -> str:
        """The table printed at the end: done, skipped, failed, time; then each failure."""
        where = "in this process" if self.workers == 0 else f"on {self.workers} worker{'s' * (self.workers > 1)}"
        lines = [f"humocap batch {self.job}: {len(self.items)} inputs {where}",
                 "| done | skipped | failed | time |", "|---:|---:|---:|---:|",
                 f"| {self.done} | {self.skipped} | {len(self.failed)} | {self.seconds:.1f} s |"]
        for i in self.failed:
            lines.append(f"FAILED {i.input}: {i.error}")
        for p in self.outputs:
            lines.append(f"wrote {p}")
        if self.manifest:
            lines.append(f"manifest: {self.manifest}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def _file_sha256(path: str) -> str:
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except IsADirectoryError:
        raise HumocapError(f"{path}: is a folder; expected a file") from None
    return h.hexdigest()


def digest(job: Job, params: dict, sources: Iterable[str]) -> str:
    """The 16 hex digits that name a result: job, humocap version, parameters, content."""
    h = hashlib.sha256()
    h.update(f"humocap-batch\0{job.name}\0{__version__}\0".encode())
    h.update(json.dumps(params, sort_keys=True, separators=(",", ":")).encode())
    for s in sources:
        h.update(b"\0" + _file_sha256(s).encode())
    return h.hexdigest()[:16]


def expand_inputs(job: Job, inputs: Iterable[str | os.PathLike]) -> list[str]:
    """Files as given and the job's files in folders (recursively, sorted), each once."""
    out, seen = [], set()
    for p in map(Path, [inputs] if isinstance(inputs, (str, os.PathLike)) else inputs):
        if p.is_dir():
            found = sorted(f for f in p.rglob("*") if f.is_file() and job.accepts(f)
                           and not f.name.startswith("."))
            if not found:
                raise HumocapError(f"{p}: no {' '.join(job.suffixes)} files in this folder for {job.name}")
        elif p.is_file():
            found = [p]
        else:
            raise FileNotFoundError(2, "no such file or folder", str(p))
        for f in found:
            key = os.path.realpath(f)
            if key not in seen:
                seen.add(key)
                out.append(str(f))
    if not out:
        raise HumocapError("inputs: expected at least one file or folder")
    return out


def _progress_bar(total: int, desc: str, show: bool):
    if not show:
        return None
    from tqdm.auto import tqdm  # an ipywidgets bar in a notebook
    return tqdm(total=total, desc=desc, unit="input", file=sys.stderr)


def run(job: str | Job, inputs: Iterable[str | os.PathLike] | str | os.PathLike, out: str | os.PathLike,
        client=None, *, params: dict | None = None, workers: int | None = None, scheduler: str | None = None,
        serial: bool = False, force: bool = False, progress: bool = True, retries: int = 0,
        on_done: Callable[[Item], None] | None = None) -> BatchResult:
    """Run ``job`` over ``inputs`` (files, or folders of the job's files), results in ``out``.

    Parameters
    ----------
    job : str or Job
        A name of :data:`humocap.batch.JOBS` (``study``, ``export``, ``suggest``) or a Job.
    inputs : path or iterable of paths
    out : path
        The results' folder (made if missing).
    client : distributed.Client, optional
        Run on its cluster.  Without one: ``serial`` runs here; ``scheduler`` (or
        ``$DASK_SCHEDULER_ADDRESS``) connects to a running cluster; else a LocalCluster
        of ``workers`` processes (default one per usable CPU) is started and closed, its
        workers importing the job's :attr:`~Job.modules` as they start.  With one task
        to do (or none) and none of ``client``, ``scheduler`` and ``workers`` given, it
        runs here: a LocalCluster would only add its start-up.
    params : dict, optional
        The job's parameters (:attr:`Job.params`; the rest take their defaults).
    force : bool
        Redo inputs whose result exists.
    progress : bool
        A tqdm bar (an ipywidgets bar in a notebook) and the dashboard's address.
    retries : int
        Re-runs of a task that raised (Dask's ``retries``); a killed worker's tasks are
        re-run by the scheduler whatever this is (see :mod:`humocap.batch.engine`).
    on_done : callable, optional
        ``on_done(item)`` as each input is done or fails.

    Returns
    -------
    BatchResult
        Its ``summary()`` is the table printed at the end; ``ok`` is False if any failed.
    """
    t0 = time.perf_counter()
    job = job if isinstance(job, Job) else get(job)
    params = job.check(params)
    files = expand_inputs(job, inputs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    items: list[Item] = []
    todo: dict[str, list[Item]] = {}                # output name -> its items (once per output)
    units: list[tuple[int, Unit]] = []
    for f in files:
        item = Item(f, None)
        items.append(item)
        try:
            sources = job.sources(f, params)
            name = job.output(stem(f), digest(job, params, sources), params)
            item.output = name
            if name in todo:                        # the same content again: one task
                todo[name].append(item)
                continue
            if (out / name).exists() and not force:
                item.status = "skipped"
                continue
            parts = tuple(job.parts(f, params))
        except (HumocapError, OSError) as exc:
            item.status, item.error = "failed", f"{type(exc).__name__}: {exc}"
            continue
        todo[name] = [item]
        units.append(Unit(f"{job.name}-{stem(f)}", parts, (job.write, (str(out / name), f, params)),
                          size=sum(os.path.getsize(s) for s in sources)))
    by_unit = {id(u): todo[Path(u.final[1][0]).name] for u in units}
    result = BatchResult(job.name, out, items)
    bar = None

    def finished(o: Outcome) -> None:
        for item in by_unit[id(o.unit)]:
            item.status = "done" if o.ok else "failed"
            item.seconds, item.error = o.seconds, o.error
            item.summary = o.value if o.ok else None
            if on_done:
                on_done(item)
        if bar is not None:
            bar.update(1)

    # one task or none: a LocalCluster would add its start-up (a second or more) and nothing
    # else, so it runs here unless a cluster was asked for (a client, an address, --workers)
    here = serial or (client is None and workers is None and not (scheduler or os.environ.get(
        "DASK_SCHEDULER_ADDRESS")) and sum(len(u.parts) or 1 for u in units) <= 1)
    with open_client(client, workers=workers, scheduler=scheduler, serial=here, preload=job.modules) as c:
        result.workers = 0 if c is None else len(c.scheduler_info()["workers"])
        result.dashboard = dashboard_link(c)
        if progress:
            shown = result.dashboard or "not served (install bokeh for Dask's dashboard)"
            where = (f"{result.workers} workers; dashboard: {shown}" if c is not None
                     else "in this process" + ("" if serial else " (one task at most: no cluster)"))
            print(f"humocap batch {job.name}: {len(units)} to do, {len(items) - len(units)} done or "
                  f"failed already; {where}", file=sys.stderr, flush=True)
        bar = _progress_bar(len(units), f"{job.name}", progress and bool(units))
        try:
            execute(units, c, on_done=finished, retries=retries)
        finally:
            if bar is not None:
                bar.close()
    result.seconds = time.perf_counter() - t0
    if job.finish is not None:
        finished_items = [i for i in items if i.status in ("done", "skipped") and i.output]
        result.outputs = list(job.finish(finished_items, out, params, result))
    result.manifest = _write_manifest(result, job, params)
    return result


def _write_manifest(result: BatchResult, job: Job, params: dict) -> Path:
    doc: dict[str, Any] = {
        "format": MANIFEST_FORMAT, "version": 1, "job": job.name, "params": params, "humocap": __version__,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "seconds": round(result.seconds, 3),
        "workers": result.workers,
        "counts": {"done": result.done, "skipped": result.skipped, "failed": len(result.failed)},
        "items": [{"input": i.input, "output": i.output, "status": i.status, "seconds": round(i.seconds, 3),
                   "error": i.error, "summary": i.summary} for i in result.items],
        "outputs": [p.name for p in result.outputs]}
    path = result.out / f"{job.name}.manifest.json"
    atomic_write_text(path, json.dumps(doc, indent=1, default=str) + "\n")
    return path
