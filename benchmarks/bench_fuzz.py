"""Benchmark: a bigger fuzz campaign of every importer than CI runs, with the counts.

The harness and the seeds are ``tests/fuzzing.py``'s (the same as ``tests/test_fuzz.py``,
with more cases and another seed): each importer (BVH, H-Anim X3D, CSV on the humanoid,
key-frame JSON) loads mutated real and humocap-written files in a forked child under a
memory cap (``RLIMIT_AS``, fork size + 768 MiB) with a 5 s limit per file.  Counted per
importer: files tried, outcomes by type (loaded, FileFormatError, raw exceptions), hangs,
crashes, and contract violations (a raw exception, a FileFormatError without the file or
without a line or field, a loaded result with non-finite values or over the memory
budget).  The target is no violation.  Every violating input is kept under ``--out``.

Usage::

    PYTHONPATH=. python benchmarks/bench_fuzz.py [--cases N] [--seed S] [--quick] [--write] [--out DIR]

``--write`` replaces the section below in ``benchmarks/RESULTS.md``.  Exit code 0 (a
measurement, not a test).
"""

from __future__ import annotations

import argparse
import datetime
import re
import sys
import tempfile
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import fuzzing  # noqa: E402  (tests/fuzzing.py, the shared harness)
import numpy as np  # noqa: E402
from results import machine_info, publish  # noqa: E402

SECTION = "## Fuzzing the importers"
CASES, QUICK_CASES = 2500, 200


def _classes(violations: list[dict]) -> Counter:
    """Violations grouped by kind, type and message, without the file's path and numbers."""
    out: Counter = Counter()
    for v in violations:
        message = v["message"].split(".json: ", 1)[-1].split(f"{v['case']}", 1)[-1].lstrip(".: ")
        message = re.sub(r"\d+(\.\d+)?", "N", message.split(" (at ")[0])[:90].replace("|", "/")
        out[v["kind"], v["type"], message] += 1
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=None, help=f"mutants per importer (default {CASES})")
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--quick", action="store_true", help=f"{QUICK_CASES} mutants per importer")
    p.add_argument("--write", action="store_true", help="replace this section of RESULTS.md")
    p.add_argument("--out", default=None, help="folder for the seeds and the failing inputs")
    args = p.parse_args()
    n = args.cases or (QUICK_CASES if args.quick else CASES)
    out = Path(args.out or tempfile.mkdtemp(prefix="humocap-fuzz-"))
    started = datetime.datetime.now(datetime.UTC)
    seeds = fuzzing.seeds(out / "seeds")
    targets = fuzzing.targets()
    rows, failed, notes = [], [], []
    for name, target in targets.items():
        report = fuzzing.run(target, fuzzing.mutants(target, seeds[name], n, seed=args.seed), out / "cases")
        print(report.summary(), flush=True)
        o = report.outcomes
        raw = {k: v for k, v in o.items() if k not in ("loaded", "FileFormatError", "hang", "crash")}
        kinds = Counter(v["kind"] for v in report.violations)
        rows.append(f"| {name} (`{target.suffix}`) | {len(seeds[name])} | {report.tried} | {o['loaded']} | "
                    f"{o['FileFormatError']} | {', '.join(f'{k} {v}' for k, v in sorted(raw.items())) or '0'} | "
                    f"{o['hang']} | {o['crash']} | {len(report.violations)} | {report.seconds:.1f} | "
                    f"{report.slowest[0]:.2f} |")
        if report.violations:
            failed.append(f"{name}: {len(report.violations)} contract violations "
                          f"({', '.join(f'{k} {v}' for k, v in sorted(kinds.items()))})")
            notes.append(f"- {name}: {', '.join(f'{k} {v}' for k, v in sorted(kinds.items()))}; by message:")
            notes += [f"  - {count} × {kind}: `{type_}`: {message}"
                      for (kind, type_, message), count in _classes(report.violations).most_common(8)]
    mutations = ", ".join(fuzzing.MUTATIONS)
    body = [f"Run {started:%Y-%m-%d %H:%M} UTC: `python benchmarks/bench_fuzz.py --cases {n} --seed "
            f"{args.seed}{' --write' if args.write else ''}`.",
            "",
            f"Machine: {machine_info(f'numpy {np.__version__}')}.",
            "",
            f"Workload: {n} mutants per importer (seeded; 1–3 stacked mutations each: {mutations}) of "
            "real files (`../shared/data`: the BVH files cut to 12 frames, the two H-Anim X3D files) "
            "and files humocap writes (BVH, X3D of keys and of a motion, CSV in degrees, radians and "
            "quaternions only, a key file); one forked child per importer for all its cases, "
            f"`RLIMIT_AS` at fork size + {fuzzing.MEMORY_CAP // 2**20} MiB, {fuzzing.TIMEOUT:g} s per "
            "file.  Contract: loads, or `FileFormatError` naming the file and a line or field; a "
            "loaded result finite and within `bvh.MAX_MOTION_BYTES`.",
            "",
            "| importer | seeds | files tried | loaded | FileFormatError | raw exceptions | hangs | crashes "
            "| contract violations | seconds | slowest file s |",
            "|---|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|",
            *rows]
    if notes:
        body += ["", "Violations (inputs kept under the run's `--out` folder):", *notes]
    publish(SECTION, body, failed, args.write)
    print(f"seeds and failing inputs: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
