"""Benchmark: the batch engine (humocap.batch) on the key-frame study.

* **speed-up**: ``humocap batch study`` over the shared BVH clips (the study's default
  settings) on 1 worker process and on 2, two ways each: on a LocalCluster started before
  the clock starts (the engine's scaling), and ``batch.run(..., workers=n)`` timed whole,
  its LocalCluster started (the workers importing the job's modules) and closed inside
  the clock (what ``humocap batch study DIR --workers n`` costs a user).  ``--rounds``
  interleaves them (1 then 2, then 2 then 1, ...); medians.  Target: >= 1.7x on 2 cores.
* **overhead**: the study of one small clip (ad_cmu1_jumping_jacks_30fps, 125 frames),
  ``batch.run`` in this process (``--serial``: the plain loop) against the same on a
  running 1-worker LocalCluster, ``--repeats`` interleaved runs each (every run
  ``force``: the work is done each time; the clip is cached in both processes alike),
  medians.  Target: Dask's extra time <= 10 % of the loop's.  That compares what Dask
  adds *per task*; a LocalCluster's start-up is paid once per batch, not per task, so it
  is measured apart: ``batch.run(small, workers=1)`` whole (a cluster started and closed
  for one clip), and ``batch.run(small)`` as a user calls it, which runs one task in this
  process (no cluster: there is nothing to share out).
* **where the time goes** on the running cluster: the task's own work in the worker (from
  the scheduler's task stream) against the same in this process, the round trips the run
  makes, the bytes each way; and the same clip on clusters with Dask's defaults (the
  nanny's ``MALLOC_TRIM_THRESHOLD_`` in the workers' environment, the workers' profiler),
  which humocap's clusters turn off.
* **extrapolation** to the CMU database (2,600 takes) on 16 workers from the 2-worker
  throughput (see the section for the assumptions).

The machine's load average (1 min) is read before and after each measurement, and the CPU
time the rest of the machine used during the benchmark (all CPUs' busy time from
/proc/stat less this process's and its workers') is reported: on a shared machine the
ratios are only as good as the machine was quiet.  ``--write`` replaces this script's
section of ``RESULTS.md`` with this run; ``--append`` keeps the section's earlier runs
(the last two) above it::

    PYTHONPATH=. python benchmarks/bench_batch.py [--write [--append]] [--rounds 3] [--repeats 15]
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from results import RESULTS, machine_info, publish  # noqa: E402

from humocap import batch  # noqa: E402

SECTION = "## Batch engine: the study on Dask"
CLIPS = HERE.parents[1] / "shared" / "data" / "bvh"
SMALL = "ad_cmu1_jumping_jacks_30fps.bvh"
CMU_TAKES, BIG_WORKERS = 2600, 16
median = statistics.median


def load() -> float:
    return os.getloadavg()[0]


def busy_seconds() -> tuple[float, float]:
    """All CPUs' busy and stolen seconds since boot (/proc/stat; (0, 0) where there is none)."""
    try:
        fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return 0.0, 0.0
    tick = os.sysconf("SC_CLK_TCK")
    user, nice, system, _idle, _iowait, irq, softirq, steal = (fields + [0] * 8)[:8]
    return (user + nice + system + irq + softirq) / tick, steal / tick


def own_seconds() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def timed_study(clips, client=None, **kw) -> tuple[float, batch.BatchResult]:
    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        result = batch.run("study", clips, out, client, force=True, progress=False, **kw)
        seconds = time.perf_counter() - t
    if not result.ok:
        raise SystemExit(result.summary())
    return seconds, result


def started(workers: int, **kw):
    t = time.perf_counter()
    client = batch.local_client(workers, preload=batch.get("study").modules, **kw)
    client.wait_for_workers(workers)
    return client, time.perf_counter() - t


def closed(client) -> float:
    t = time.perf_counter()
    cluster = client.cluster
    client.close()
    cluster.close()
    return time.perf_counter() - t


@contextlib.contextmanager
def environ_kept():
    """This process's environment as it was, after: a nanny with Dask's defaults writes its
    workers' MALLOC_TRIM_THRESHOLD_ into it, and every process spawned later would inherit it."""
    env = dict(os.environ)
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(env)


def noop() -> None:
    return None


def compute_seconds(client, since: float, prefix: str) -> list[float]:
    """Seconds each task whose key starts with ``prefix`` computed on its worker (the
    scheduler's task stream, since ``since``, time.time())."""
    out = []
    for rec in client.get_task_stream(start=since):
        key = rec.get("key")
        key = key[0] if isinstance(key, tuple) else key
        if str(key).startswith(prefix):
            out += [s["stop"] - s["start"] for s in rec.get("startstops", ()) if s.get("action") == "compute"]
    return out


def wire_bytes(small: Path) -> tuple[int, int]:
    """Bytes of the small clip's task as Dask pickles it, and of the record it returns."""
    from distributed.protocol.pickle import dumps
    job = batch.get("study")
    params = job.check({})
    (fn, args), = job.parts(str(small), params)
    task = dumps((fn, args, job.write, ("out/x.study.json", str(small), params)))
    record = dumps({"clips": [small.stem], "cpu_seconds": 0.123456})
    return len(task), len(record)


# ----------------------------------------------------------------------------- the measurements
def speedup(clips, rounds: int, loads: list) -> dict:
    warm = {1: [], 2: []}
    fresh = {1: [], 2: []}
    startup = {1: [], 2: []}
    cpu = {1: [], 2: []}
    threaded = []
    for r in range(rounds):
        for n in ((1, 2) if r % 2 == 0 else (2, 1)):
            client, s = started(n)
            startup[n].append(s)
            try:
                loads.append(load())
                seconds, result = timed_study(clips, client)
                loads.append(load())
            finally:
                closed(client)
            warm[n].append(seconds)
            cpu[n].append(sum((i.summary or {}).get("cpu_seconds", 0.0) for i in result.items))
            seconds, _ = timed_study(clips, workers=n)
            fresh[n].append(seconds)
            loads.append(load())
        client, _ = started(1, threads=2)                # one process, two threads: the GIL
        try:
            threaded.append(timed_study(clips, client)[0])
        finally:
            closed(client)
    return {"threads": median(threaded), "warm": {n: median(v) for n, v in warm.items()},
            "fresh": {n: median(v) for n, v in fresh.items()}, "startup": {n: median(v) for n, v in startup.items()},
            "cpu": {n: median(v) for n, v in cpu.items()},
            "runs": {n: (warm[n], fresh[n]) for n in (1, 2)}}


def overhead(small: Path, repeats: int, loads: list) -> dict:
    import distributed
    ours, t_ours = started(1, silence_logs=logging.CRITICAL)
    with environ_kept():
        dflt, _ = started(1, silence_logs=logging.CRITICAL, tuned=False)
    clusters = {"ours": ours, "dask defaults": dflt}
    runs = {"loop": [], **{k: [] for k in clusters}}
    items = {k: [] for k in runs}
    rtt = {"noop task": [], "scheduler_info": [], "nthreads": []}
    since = {}
    try:
        timed_study([small], serial=True)               # warm: imports, the clip's cache, both sides
        for c in clusters.values():
            c.get_task_stream()                         # starts the scheduler's task stream
            timed_study([small], c)
            c.submit(noop, pure=False).result()
        since = time.time()
        loads.append(load())
        for _ in range(repeats):
            s, r = timed_study([small], serial=True)
            runs["loop"].append(s)
            items["loop"].append(r.items[0].seconds)
            for name, c in clusters.items():
                s, r = timed_study([small], c)
                runs[name].append(s)
                items[name].append(r.items[0].seconds)
            t = time.perf_counter()
            ours.submit(noop, pure=False).result()
            rtt["noop task"].append(time.perf_counter() - t)
            t = time.perf_counter()
            ours.scheduler_info()
            rtt["scheduler_info"].append(time.perf_counter() - t)
            t = time.perf_counter()
            ours.nthreads()
            rtt["nthreads"].append(time.perf_counter() - t)
        loads.append(load())
        compute = {name: median(compute_seconds(c, since, "study-")) for name, c in clusters.items()}
    finally:
        closed(dflt)
        t_close = closed(ours)
    # what a user pays for one small clip: a cluster started for it, or (the default) none
    fresh = [timed_study([small], workers=1)[0] for _ in range(3)]
    default = [timed_study([small])[0] for _ in range(3)]
    loads.append(load())
    task_bytes, record_bytes = wire_bytes(small)
    return {"runs": {k: median(v) for k, v in runs.items()}, "items": {k: median(v) for k, v in items.items()},
            "compute": compute, "rtt": {k: median(v) for k, v in rtt.items()}, "fresh": median(fresh),
            "default": median(default), "startup": t_ours, "close": t_close, "task_bytes": task_bytes,
            "record_bytes": record_bytes, "distributed": distributed.__version__}


# ----------------------------------------------------------------------------- the report
def report(args, clips, sp: dict, ov: dict, loads: list, others: float, steal: float, wall: float) -> tuple:
    small_ms = {k: v * 1000 for k, v in ov["runs"].items()}
    loop = small_ms["loop"]
    over = small_ms["ours"] / loop - 1.0
    over_dflt = small_ms["dask defaults"] / loop - 1.0
    sw, sf = sp["warm"][1] / sp["warm"][2], sp["fresh"][1] / sp["fresh"][2]
    per_clip_2 = sp["fresh"][2] / len(clips)
    t_big = CMU_TAKES * per_clip_2 * 2 / BIG_WORKERS
    failed = []
    if min(sw, sf) < 1.7:
        failed.append(f"speed-up on 2 workers {sw:.2f}x (started cluster) / {sf:.2f}x (whole) < 1.7x")
    if over > 0.10:
        failed.append(f"Dask's overhead on one small clip {over:.1%} > 10 %")
    here_task = ov["items"]["loop"] * 1000
    worker_task = ov["compute"]["ours"] * 1000
    dflt_task = ov["compute"]["dask defaults"] * 1000
    messaging = ov["items"]["ours"] * 1000 - worker_task
    rtt = {k: v * 1000 for k, v in ov["rtt"].items()}
    rest = small_ms["ours"] - ov["items"]["ours"] * 1000 - rtt["scheduler_info"]
    rest_loop = loop - here_task
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    runs = "; ".join(f"{n} worker{'s' * (n > 1)}: " + ", ".join(f"{x:.1f}" for x in sp["runs"][n][0]) + " s started, "
                     + ", ".join(f"{x:.1f}" for x in sp["runs"][n][1]) + " s whole" for n in (1, 2))
    body = [
        f"### Run {stamp}",
        "",
        f"`python benchmarks/bench_batch.py --rounds {args.rounds} --repeats {args.repeats}`; "
        + machine_info(f"dask {__import__('dask').__version__}, distributed {ov['distributed']}") + ".",
        "",
        f"Load average (1 min) during the runs: {min(loads):.1f} to {max(loads):.1f} on {os.cpu_count()} CPUs. "
        f"Other processes used {others:.0f} CPU-s of the {wall * (os.cpu_count() or 1):.0f} the machine had "
        f"in the benchmark's {wall:.0f} s ({others / max(wall * (os.cpu_count() or 1), 1e-9):.0%}; "
        f"the hypervisor stole {steal:.0f} s more): other engineers' tests and benchmarks.",
        "",
        "| measurement | value | target |",
        "|---|---:|---:|",
        f"| study of the {len(clips)} shared clips (10 clip studies), 1 worker, cluster started before "
        f"(median of {args.rounds}) | {sp['warm'][1]:.1f} s | |",
        f"| the same, 2 workers | {sp['warm'][2]:.1f} s | |",
        f"| **speed-up, 2 workers, cluster started before** | **{sw:.2f}x** | >= 1.7x |",
        f"| `batch.run(clips, workers=n)` whole (cluster start-up and close inside), 1 / 2 workers | "
        f"{sp['fresh'][1]:.1f} s / {sp['fresh'][2]:.1f} s | |",
        f"| **speed-up, 2 workers, start-up included** | **{sf:.2f}x** | >= 1.7x |",
        f"| 1 worker process of 2 threads, cluster started before | {sp['threads']:.1f} s "
        f"({sp['warm'][1] / sp['threads']:.2f}x) | |",
        f"| LocalCluster start-up (workers importing the study), 1 / 2 workers | {sp['startup'][1]:.1f} s / "
        f"{sp['startup'][2]:.1f} s | |",
        f"| CPU time of the tasks, 1 / 2 workers | {sp['cpu'][1]:.1f} s / {sp['cpu'][2]:.1f} s | |",
        f"| one small clip ({SMALL}): `batch.run` in this process, the loop (median of {args.repeats}) | "
        f"{loop:.0f} ms | |",
        f"| the same on a running 1-worker LocalCluster | {small_ms['ours']:.0f} ms | |",
        f"| **Dask's overhead on one small clip, per task** | **{over:+.1%}** | <= 10 % |",
        f"| the same on a cluster with Dask's defaults (MALLOC_TRIM_THRESHOLD_, profiler), as before | "
        f"{small_ms['dask defaults']:.0f} ms ({over_dflt:+.1%}) | |",
        f"| `batch.run(small, workers=1)`: a LocalCluster started and closed for one clip | "
        f"{ov['fresh'] * 1000:.0f} ms ({ov['fresh'] * 1000 / loop - 1:+.0%}) | |",
        f"| `batch.run(small)` as a user calls it (one task: in this process, no cluster) | "
        f"{ov['default'] * 1000:.0f} ms ({ov['default'] * 1000 / loop - 1:+.1%}) | |",
        f"| extrapolated: {CMU_TAKES} takes on {BIG_WORKERS} workers | {t_big / 60:.0f} min | |",
        "",
        f"Each run (s): {runs}.",
        "",
        f"Where the small clip's time goes (ms, medians of {args.repeats}; the loop / the running cluster):",
        "",
        "| part | loop | cluster |",
        "|---|---:|---:|",
        f"| the task's own work: the clip's study and its file written (on the worker: the scheduler's task "
        f"stream) | {here_task:.1f} | {worker_task:.1f} |",
        f"| the same task on a worker with Dask's defaults | | {dflt_task:.1f} |",
        f"| handing the task out and its record back (submit → result, less the work) | | {messaging:.1f} |",
        f"| of which a no-op task's round trip | | {rtt['noop task']:.1f} |",
        f"| the run's other round trips: the workers' count (`scheduler_info`), threads (`nthreads`, "
        f"once a second at most) | | {rtt['scheduler_info']:.1f} + {rtt['nthreads']:.1f} |",
        f"| the rest, the same code both ways: inputs, hashing, the study's report, the manifest | "
        f"{rest_loop:.1f} | {rest:.1f} |",
        f"| bytes on the wire: the task (functions by reference, a path, the settings) / the record back | "
        f"| {ov['task_bytes']} / {ov['record_bytes']} B |",
        "",
        f"The per-task figure is the target's: a batch starts its cluster once, so its start-up "
        f"({ov['startup']:.1f} s here for 1 worker, {ov['close']:.1f} s to close) is paid per batch, not per "
        "clip, and is in the whole-run speed-up above; for one small clip it would be several times the "
        "work, which is why `batch.run` runs a single task in this process unless a cluster is asked for.",
        "",
        f"Extrapolation: the 2-worker whole run took {per_clip_2:.2f} s of wall time per clip (as captured "
        f"and, for the 120 fps clips, at 30 fps); {CMU_TAKES} takes × that × 2/{BIG_WORKERS} = "
        f"{t_big / 60:.0f} min, which assumes (1) the shared clips' mix of lengths is the database's "
        f"(their mean is {sum(c.stat().st_size for c in clips) / len(clips) / 1e6:.2f} MB of BVH a clip), "
        f"(2) the 2-worker parallel efficiency ({sf / 2:.0%}) holds at {BIG_WORKERS} workers of the same speed "
        "(the tasks share nothing but the scheduler, a few ms a task, handed out one per free thread), and "
        "(3) the files are on storage every worker reads at disk speed.",
    ]
    return body, failed


def earlier_runs(keep: int = 2) -> list[str]:
    """The last ``keep`` ``### Run`` blocks of this section in RESULTS.md."""
    if not RESULTS.exists():
        return []
    lines = RESULTS.read_text(encoding="utf-8").splitlines()
    try:
        start = lines.index(SECTION)
    except ValueError:
        return []
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    blocks, cur = [], None
    for line in lines[start + 1:end]:
        if line.startswith("### Run "):
            cur = [line]
            blocks.append(cur)
        elif cur is not None:
            cur.append(line)
    out = []
    for b in blocks[-keep:]:
        while b and not b[-1].strip():
            b.pop()
        out += b + [""]
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--write", action="store_true", help="write the results to RESULTS.md")
    parser.add_argument("--append", action="store_true", help="with --write: keep the section's last 2 runs")
    parser.add_argument("--rounds", type=int, default=3, help="1- and 2-worker runs of each kind, interleaved")
    parser.add_argument("--repeats", type=int, default=15, help="runs of the small clip, each way")
    args = parser.parse_args()
    clips = sorted(CLIPS.glob("*.bvh"))
    t0, (busy0, steal0), own0 = time.perf_counter(), busy_seconds(), own_seconds()
    loads = [load()]
    sp = speedup(clips, args.rounds, loads)
    ov = overhead(CLIPS / SMALL, args.repeats, loads)
    wall = time.perf_counter() - t0
    busy1, steal1 = busy_seconds()
    others = max(0.0, (busy1 - busy0) - (own_seconds() - own0))
    body, failed = report(args, clips, sp, ov, loads, others, steal1 - steal0, wall)
    intro = [
        "Each run below is one `bench_batch.py` run (its docstring says what each line measures); the machine "
        "is shared, so the load and what else ran are given with each, and the ratios mean something only "
        "when the other processes left the CPUs mostly free.",
        "",
        "Before these runs (21:52, at load 0 to 0.9) the engine measured 1.65x on 2 workers and +27 % (51 ms) "
        "on one small clip. Where the 51 ms went: the task itself ran slower on the worker. Dask's nanny sets "
        "`MALLOC_TRIM_THRESHOLD_=65536` in its workers' environment; any such setting turns off glibc's "
        "dynamic mmap threshold, so every numpy temporary over 128 kB is mapped and unmapped again (page "
        "faults, zeroed pages): +25 to 35 % of CPU on the study's tasks (the row \"the same task on a worker "
        "with Dask's defaults\" below; set on the loop in this process, the variable slowed the same task "
        "from 184 to 230 ms of CPU, by hand). "
        "The rest is round trips (submit → result, the workers' count): the task and its record are a few "
        "hundred bytes, the hashing, atomic writes, report and manifest are the same code both ways, and "
        "the worker's imports were warm in both. humocap's LocalCluster now leaves that variable out and "
        "the workers' profiler off, its workers import the job's modules as they start, tasks are handed "
        "out one per free thread (largest parts first, so the workers finish together), a clip resampled "
        "to 30 fps starts from the worker's cached capture, and a run with one task does not start a "
        "cluster. Processes, not threads: the study's tasks hold the GIL much of the time, so two threads in "
        "one process gain less than two processes (the row \"1 worker process of 2 threads\"). The nanny "
        "stays: it restarts a killed worker.",
        ""]
    publish(SECTION, intro + (earlier_runs() if args.append else []) + body, failed, args.write)
    return 0


if __name__ == "__main__":
    sys.exit(main())
