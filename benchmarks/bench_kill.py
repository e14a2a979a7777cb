"""Benchmark: key files under SIGKILL and a second editor, and the time to load many keys.

* **kills**: the campaign of ``tests/test_kill.py`` (200 forked writers of one key file,
  in turn a ``PoseSession`` writing by its autosave thread, one writing by ``save()`` and
  a plain ``KeyframeSet.save``, each SIGKILLed after a random 0-60 ms, then a second
  editor that had the file open all along edits and saves): kills, torn files, temp files present after a
  kill and left after the next open, conflicts detected / missed / false alarms.
* **loading**: ``KeyframeSet.load`` of 10,000 keys (and with ``--big`` 130,000) of the
  16-joint humanoid, every key with entered Euler angles (the editor's keys), best of 3
  rounds (1 for ``--big``), and the peak resident memory of a fresh child process that
  loads the file (VmHWM), beside the same for ``json.loads`` of the file alone (the floor
  of the standard library's parser).

Targets: no torn file, no temp file after an open, every second editor detected; 10,000
keys load in <= 1 s.  ``--write`` replaces this script's section of ``RESULTS.md``::

    PYTHONPATH=. python benchmarks/bench_kill.py [--write] [--big] [--kills N]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

from results import machine_info, publish  # noqa: E402
from test_kill import run_kill_campaign  # noqa: E402

from humocap import KeyframeSet, Pose, Skeleton  # noqa: E402

SECTION = "## Key files: kill test and loading"

PEAK = textwrap.dedent("""
    import sys, time, json
    path, what = sys.argv[1], sys.argv[2]
    t = time.perf_counter()
    if what == "load":
        from humocap import KeyframeSet
        t = time.perf_counter()
        n = len(KeyframeSet.load(path))
    else:
        with open(path, encoding="utf-8") as f:
            n = len(json.load(f)["keys"])
    seconds = time.perf_counter() - t
    peak = [int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM")][0]
    print(n, seconds, peak / 1024)
""")


def key_file(folder: Path, n: int) -> Path:
    """``n`` keys with entered Euler angles; written once, then its lines repeated."""
    sk = Skeleton.humanoid()
    rng = np.random.default_rng(7)
    unit = min(n, 10_000)
    keys = KeyframeSet(sk, 30, n)
    for f in range(unit):
        keys.set(f, Pose.from_euler(sk, rng.normal(size=3), rng.uniform(-3, 3, (len(sk), 3))))
    path = folder / f"keys{n}.humocap.json"
    keys.save(path)
    if n == unit:
        return path
    text = path.read_text(encoding="utf-8")
    head, rest = text.split('"keys": [\n', 1)
    body, tail = rest.rsplit("\n ]", 1)
    lines = body.split(",\n")
    out = []
    for r in range(-(-n // unit)):
        for line in lines:
            pre, post = line.split('"frame": ', 1)
            frame, post = post.split(",", 1)
            if int(frame) + unit * r < n:
                out.append(f'{pre}"frame": {int(frame) + unit * r},{post}')
    path.write_text(head + '"keys": [\n' + ",\n".join(out) + "\n ]" + tail, encoding="utf-8")
    return path


def child(path: Path, what: str) -> tuple[int, float, float]:
    out = subprocess.run([sys.executable, "-c", PEAK, str(path), what], capture_output=True, text=True,
                         check=True, timeout=1800).stdout.split()
    return int(out[0]), float(out[1]), float(out[2])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--write", action="store_true", help="write the results to RESULTS.md")
    parser.add_argument("--big", action="store_true", help="also 130,000 keys (minutes, ~2 GB)")
    parser.add_argument("--kills", type=int, default=200)
    args = parser.parse_args()
    failed: list[str] = []
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "kills").mkdir()
        counts, seconds = run_kill_campaign(work / "kills", args.kills)
        for name in ("torn", "temps_left_after_open", "missed", "false_alarms"):
            if counts[name]:
                failed.append(f"{name}: {counts[name]}")
        rows = []
        for n in (10_000, 130_000) if args.big else (10_000,):
            path = key_file(work, n)
            size = path.stat().st_size / 1e6
            if n <= 10_000:
                best = min(_timed(path) for _ in range(3))
            else:
                best = _timed(path)
            got, load_s, load_peak = child(path, "load")
            _, json_s, json_peak = child(path, "json")
            assert got == n
            rows.append(f"| {n:,} | {size:.0f} MB | {best:.2f} s | {load_peak:.0f} MB | {json_s:.2f} s | "
                        f"{json_peak:.0f} MB |")
            if n == 10_000 and best > 1.0:
                failed.append(f"10,000 keys load in {best:.2f} s (target <= 1 s)")
            path.unlink()
    body = [
        f"Run {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}: `python benchmarks/bench_kill.py --write"
        f"{' --big' if args.big else ''}`.",
        "",
        f"Machine: {machine_info('numpy ' + np.__version__)}; load average "
        f"{' / '.join(f'{x:.2f}' for x in load)} (1 / 5 / 15 min) at the start, "
        f"{' / '.join(f'{x:.2f}' for x in os.getloadavg())} at the end.",
        "",
        f"Kills: a 10-key file (400 frames, 16 joints); {counts['kills']} writers forked from one process "
        "that imported humocap, each editing a key and writing in a loop (in turn a `PoseSession` by its "
        "autosave thread, one by `save()`, and a plain `KeyframeSet.save`), SIGKILLed after a random "
        "0-60 ms; then a "
        "second `PoseSession`, open on the file since before the writer started, edits and saves "
        f"({seconds:.0f} s in all; `tests/test_kill.py` runs the same in CI).",
        "",
        "| count | value | target |",
        "|---|---:|---:|",
        f"| kills | {counts['kills']} | |",
        f"| torn files (unparseable, or neither the old nor a new state) | {counts['torn']} | 0 |",
        f"| temp/lock files present right after a kill (it landed inside a write) | "
        f"{counts['temps_seen_after_kill']} | |",
        f"| temp/lock files left after the next open | {counts['temps_left_after_open']} | 0 |",
        f"| kills after the writer had changed the file | {counts['changed']} | |",
        f"| second editor told of the change (detected / missed / false alarms) | {counts['detected']} / "
        f"{counts['missed']} / {counts['false_alarms']} | all / 0 / 0 |",
        "",
        "Loading (every key with entered Euler angles; `load` best of 3, peak memory of a fresh "
        "process; `json.loads` of the same file alone for comparison):",
        "",
        "| keys | file | `KeyframeSet.load` | its peak RSS | `json.load` alone | its peak RSS |",
        "|---:|---:|---:|---:|---:|---:|",
        *rows,
    ]
    publish(SECTION, body, failed, args.write)


def _timed(path: Path) -> float:
    t = time.perf_counter()
    KeyframeSet.load(path)
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
