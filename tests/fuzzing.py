"""The fuzz harness shared by ``tests/test_fuzz.py`` and ``benchmarks/bench_fuzz.py``:
mutate seed files and load each one in a child process, under a memory cap and a time
limit, against the importers' contract.

The contract (issue 13) for every importer: a file either loads or raises
:class:`humocap.errors.FileFormatError` whose message names the file and whose ``line``
or ``field`` says where; no load takes longer than :data:`TIMEOUT` seconds; memory stays
under a cap (``resource.setrlimit(RLIMIT_AS)`` in the child).  A load that succeeds may
also be checked (:attr:`Target.check`: e.g. finite values, a clip within the memory
budget).

How it runs.  One forked child runs many cases (a fork per case would cost more than most
loads): the parent sends a case (its file name and bytes) down a pipe, the child writes
the file, loads it and answers with one JSON line (no pickle in either direction).  When
no answer comes within the timeout the child is killed and the case is a **hang**; when
the child dies it is a **crash**; either way a new child takes the next case.  Every case
that breaks the contract is saved (its bytes and a ``.txt`` saying what happened) under
the report's folder, so it can be replayed alone.

Mutations (seeded, 1 to 3 stacked per case): byte flips, truncation, ordinary numbers
changed (so that many files still load and the later stages run), huge numbers
(``1e308``, 5000 digits, ``2**64 + 1``), NaN/Inf, wrong types (words and JSON values of
another type), deep nesting (XML elements, BVH joints, JSON arrays, a multi-line CSV
cell), duplicated, deleted and swapped lines, duplicated JSON keys and a splice of
another seed.
"""

from __future__ import annotations

import faulthandler
import json
import multiprocessing
import os
import re
import resource
import signal
import time
import traceback
import warnings
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from humocap.errors import FileFormatError

__all__ = ["TIMEOUT", "MEMORY_CAP", "Target", "Case", "Report", "mutants", "run", "MUTATIONS"]

#: Seconds a load may take before it counts as a hang.
TIMEOUT = 5.0
#: Bytes the child's address space may grow beyond its size at the fork.
MEMORY_CAP = 768 * 2**20


@dataclass(frozen=True)
class Target:
    """An importer under test: ``load(path)`` runs in the child; ``check(result)`` returns
    a problem with a successful load (a string) or None; ``nest`` builds ``depth`` levels
    of nesting in the format (a string to insert), or None for no such mutation."""

    name: str
    suffix: str
    load: Callable[[str], object]
    check: Callable[[object], str | None] | None = None
    nest: Callable[[int], str] | None = None


@dataclass(frozen=True)
class Case:
    name: str        # a file name without the suffix: <target>-<seed>-<index>-<mutations>
    data: bytes


@dataclass
class Report:
    """What a campaign found: counts by outcome and the cases that broke the contract."""

    target: str
    folder: Path
    tried: int = 0
    outcomes: Counter = field(default_factory=Counter)   # "loaded", exception type, "hang", "crash"
    violations: list[dict] = field(default_factory=list)  # {"case", "kind", "type", "message", "saved"}
    seconds: float = 0.0
    slowest: tuple[float, str] = (0.0, "")

    @property
    def hangs(self) -> int:
        return self.outcomes["hang"]

    @property
    def crashes(self) -> int:
        return self.outcomes["crash"]

    def summary(self) -> str:
        lines = [f"{self.target}: {self.tried} files in {self.seconds:.1f} s "
                 f"(slowest {self.slowest[0]:.2f} s: {self.slowest[1]}): "
                 + ", ".join(f"{k} {v}" for k, v in sorted(self.outcomes.items()))]
        lines += [f"  {v['kind']}: {v['case']}: {v['type']}: {v['message'][:300]} (saved {v['saved']})"
                  for v in self.violations[:20]]
        if len(self.violations) > 20:
            lines.append(f"  ... and {len(self.violations) - 20} more")
        return "\n".join(lines)


# ============================================================================ mutations
_NUMBER = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
HUGE = [b"1e308", b"-1e308", b"1e309", b"9" * 5000, b"1" + b"0" * 400, b"1e-400", b"18446744073709551617",
        b"4294967296", b"1e9", b"2e9", b"-0", b"1e5", b"100000000"]
NON_FINITE = [b"nan", b"NaN", b"inf", b"-inf", b"Infinity", b"-Infinity"]
BENIGN = [b"0", b"1", b"-1", b"0.5", b"-0.25", b"90", b"-180", b"359.9", b"0.001", b"2", b"12", b"30"]
WRONG = [b"abc", b"true", b"null", b"[]", b"{}", b'""', b"0x10", b"1,5", b"1_0", b"\xef\xbc\x91", b"", b" ",
         b"[1, 2]", b'{"a": 1}', b"1.2.3", b"--1", b"\xe9"]


def _pick(rng: np.random.Generator, items: Sequence):
    return items[int(rng.integers(len(items)))]


def _replace_number(data: bytes, rng: np.random.Generator, values: list[bytes]) -> bytes:
    numbers = list(_NUMBER.finditer(data[:200_000]))
    if not numbers:
        return data + _pick(rng, values)
    m = _pick(rng, numbers)
    return data[:m.start()] + _pick(rng, values) + data[m.end():]


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


def _flip(data, rng, seeds, target):
    b = bytearray(data)
    for _ in range(int(rng.integers(1, 9))):
        if b:
            b[int(rng.integers(len(b)))] ^= 1 << int(rng.integers(8))
    return bytes(b)


def _truncate(data, rng, seeds, target):
    return data[:int(rng.integers(len(data) + 1))]


def _huge(data, rng, seeds, target):
    return _replace_number(data, rng, HUGE)


def _tweak(data, rng, seeds, target):
    """A number replaced by another ordinary one: the file often stays valid, so the
    stages after parsing are exercised too."""
    return _replace_number(data, rng, BENIGN)


def _non_finite(data, rng, seeds, target):
    return _replace_number(data, rng, NON_FINITE)


def _wrong_type(data, rng, seeds, target):
    if target.suffix == ".json" and rng.random() < 0.6:
        return _json_wrong_type(data, rng)
    return _replace_number(data, rng, WRONG)


def _json_wrong_type(data: bytes, rng: np.random.Generator) -> bytes:
    """A random value of the JSON document replaced by one of another type."""
    try:
        doc = json.loads(data)
    except (ValueError, RecursionError):
        return _replace_number(data, rng, WRONG)
    paths: list[tuple] = []
    stack: list[tuple] = [()]
    while stack and len(paths) < 5000:
        p = stack.pop()
        paths.append(p)
        v = _at(doc, p)
        if isinstance(v, dict):
            stack.extend(p + (k,) for k in v)
        elif isinstance(v, list):
            stack.extend(p + (i,) for i in range(min(len(v), 50)))
    p = _pick(rng, paths[1:] or paths)
    old = _at(doc, p)
    choices = [None, True, 0, -1, 1e308, 10**30, "x", "", [], {}, [old], {"value": old}, [[[]]], 3.5]
    new = _pick(rng, [c for c in choices if type(c) is not type(old)])
    if not p:
        return json.dumps(new).encode()
    _at(doc, p[:-1])[p[-1]] = new
    return json.dumps(doc).encode()


def _at(doc, path: tuple):
    for k in path:
        doc = doc[k]
    return doc


def _nest(data, rng, seeds, target):
    if target.nest is None:
        return _duplicate_line(data, rng, seeds, target)
    depth = int(_pick(rng, [50, 1000, 20_000, 200_000]))
    lines = _lines(data)
    k = int(rng.integers(len(lines)))
    return b"\n".join(lines[:k] + [target.nest(depth).encode()] + lines[k:])


def _duplicate_line(data, rng, seeds, target):
    lines = _lines(data)
    k = int(rng.integers(len(lines)))
    times = int(_pick(rng, [1, 1, 2, 100]))
    return b"\n".join(lines[:k] + [lines[k]] * times + lines[k:])


def _delete_line(data, rng, seeds, target):
    lines = _lines(data)
    del lines[int(rng.integers(len(lines)))]
    return b"\n".join(lines)


def _swap_lines(data, rng, seeds, target):
    lines = _lines(data)
    a, b = int(rng.integers(len(lines))), int(rng.integers(len(lines)))
    lines[a], lines[b] = lines[b], lines[a]
    return b"\n".join(lines)


def _duplicate_field(data, rng, seeds, target):
    """A ``"key": value`` (JSON), ``name='value'`` (XML) or ``a,b`` cell repeated in place."""
    pattern = {".json": rb'"\w+": [^,{}\[\]]+,', ".x3d": rb"\w+='[^']*'"}.get(target.suffix, rb"[^,\s]+,")
    found = list(re.finditer(pattern, data[:200_000]))
    if not found:
        return _duplicate_line(data, rng, seeds, target)
    m = _pick(rng, found)
    return data[:m.end()] + b" " + m.group(0) + data[m.end():]


def _splice(data, rng, seeds, target):
    other = _pick(rng, seeds).data
    a = int(rng.integers(len(data) + 1))
    b = int(rng.integers(len(other) + 1))
    return data[:a] + other[b:b + int(rng.integers(1, 2000))] + data[a:]


#: name → mutation(data, rng, seeds, target) → data
MUTATIONS: dict[str, Callable] = {
    "flip": _flip, "truncate": _truncate, "tweak": _tweak, "huge": _huge, "nonfinite": _non_finite,
    "type": _wrong_type, "nest": _nest, "dupline": _duplicate_line, "delline": _delete_line,
    "swap": _swap_lines, "dupfield": _duplicate_field, "splice": _splice,
}
_WEIGHTS = {"flip": 2, "truncate": 1, "tweak": 4, "huge": 3, "nonfinite": 2, "type": 3, "nest": 1, "dupline": 2,
            "delline": 2, "swap": 1, "dupfield": 2, "splice": 1}


def mutants(target: Target, seeds: Sequence[Case], n: int, seed: int = 7) -> list[Case]:
    """``n`` seeded mutants of ``seeds`` (cycled), each 1 to 3 stacked mutations."""
    rng = np.random.default_rng(seed)
    names = list(MUTATIONS)
    p = np.array([_WEIGHTS[k] for k in names], float)
    p /= p.sum()
    out = []
    for i in range(n):
        base = seeds[i % len(seeds)]
        data, done = base.data, []
        for _ in range(int(rng.integers(1, 4))):
            op = names[int(rng.choice(len(names), p=p))]
            data = MUTATIONS[op](data, rng, seeds, target)
            done.append(op)
        out.append(Case(f"{target.name}-{base.name}-{i:05d}-{'+'.join(done)}", data))
    return out


# ============================================================================ the child
def _address_space() -> int:
    with open("/proc/self/status") as f:
        return int(re.search(r"VmSize:\s+(\d+)\s+kB", f.read()).group(1)) * 1024


def _child(conn, target: Target, folder: str, memory_cap: int) -> None:
    """Load case after case until an empty message; answer each with one JSON line."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)         # the parent handles ^C
    faulthandler.disable()                               # a crash dies at once (pytest enables it)
    limit = _address_space() + memory_cap
    resource.setrlimit(resource.RLIMIT_AS, (limit, resource.getrlimit(resource.RLIMIT_AS)[1]))
    resource.setrlimit(resource.RLIMIT_CORE, (0, resource.getrlimit(resource.RLIMIT_CORE)[1]))  # no core files
    warnings.simplefilter("ignore")
    while True:
        message = conn.recv_bytes()
        if not message:
            return
        name, _, data = message.partition(b"\0")
        path = os.path.join(folder, name.decode() + target.suffix)
        with open(path, "wb") as f:
            f.write(data)
        conn.send_bytes(json.dumps(_load(target, path)).encode())
        os.unlink(path)


def _load(target: Target, path: str) -> dict:
    """One load, judged by the contract: {"outcome", "type", "message", "kind"}."""
    start = time.perf_counter()
    try:
        result = target.load(path)
    except FileFormatError as exc:
        out = {"outcome": "FileFormatError", "type": "FileFormatError", "message": str(exc)}
        if exc.path != path or path not in str(exc):
            out["kind"] = "error without the file"
        elif exc.line is None and exc.field is None:
            out["kind"] = "error without a line or field"
    except BaseException as exc:                         # noqa: BLE001 - the point of fuzzing
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        out = {"outcome": type(exc).__name__, "type": type(exc).__name__, "kind": "raw exception",
               "message": f"{str(exc)[:500]}{where}"}
    else:
        out = {"outcome": "loaded", "type": "", "message": ""}
        problem = target.check(result) if target.check else None
        if problem:
            out.update(kind="bad result", message=problem)
    out["seconds"] = time.perf_counter() - start
    return out


# ============================================================================ the parent
class _Worker:
    def __init__(self, target: Target, folder: Path, memory_cap: int):
        ctx = multiprocessing.get_context("fork")
        self.conn, child_conn = ctx.Pipe()
        self.process = ctx.Process(target=_child, args=(child_conn, target, str(folder), memory_cap),
                                   daemon=True)
        self.process.start()
        child_conn.close()

    def ask(self, case: Case, timeout: float) -> dict | str:
        """The child's answer, or ``"hang"`` (no answer in time) or ``"crash"`` (it died)."""
        try:
            self.conn.send_bytes(case.name.encode() + b"\0" + case.data)
            if not self.conn.poll(timeout):
                return "hang"
            return json.loads(self.conn.recv_bytes())
        except (EOFError, OSError):                      # it died
            return "crash"

    def stop(self, kill: bool = False) -> None:
        if kill and self.process.is_alive():
            os.kill(self.process.pid, signal.SIGKILL)
        elif self.process.is_alive():
            try:
                self.conn.send_bytes(b"")
            except OSError:
                pass
        self.process.join(5)
        if self.process.is_alive():
            os.kill(self.process.pid, signal.SIGKILL)
            self.process.join()
        self.conn.close()


def run(target: Target, cases: Sequence[Case], folder: str | os.PathLike, *,
        timeout: float = TIMEOUT, memory_cap: int = MEMORY_CAP) -> Report:
    """Load every case in a child process; count the outcomes and save what breaks the
    contract under ``folder/<target name>/``."""
    folder = Path(folder) / target.name
    work = folder / "work"
    work.mkdir(parents=True, exist_ok=True)
    report = Report(target.name, folder)
    worker = _Worker(target, work, memory_cap)
    start = time.perf_counter()
    try:
        for case in cases:
            report.tried += 1
            answer = worker.ask(case, timeout)
            if isinstance(answer, str):
                kind = answer
                if kind == "crash":
                    worker.process.join(timeout)         # it is exiting: its exit code
                worker.stop(kill=True)
                code = worker.process.exitcode
                message = (f"no answer within {timeout:g} s" if kind == "hang" else
                           f"the child died (exit code {code}"
                           + (f", signal {signal.Signals(-code).name})" if code and code < 0 else ")"))
                answer = {"outcome": kind, "type": kind, "kind": kind, "message": message,
                          "seconds": timeout if kind == "hang" else 0.0}
                worker = _Worker(target, work, memory_cap)
            report.outcomes[answer["outcome"]] += 1
            if answer["seconds"] > report.slowest[0]:
                report.slowest = (answer["seconds"], case.name)
            if "kind" in answer:
                saved = folder / (case.name + target.suffix)
                saved.write_bytes(case.data)
                saved.with_suffix(saved.suffix + ".txt").write_text(
                    f"{answer['kind']}: {answer['type']}: {answer['message']}\n")
                report.violations.append({"case": case.name, "kind": answer["kind"],
                                          "type": answer["type"], "message": answer["message"],
                                          "saved": str(saved)})
    finally:
        worker.stop()
        report.seconds = time.perf_counter() - start
    return report


# ============================================================================ humocap's importers
SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def _finite_motion(motion) -> str | None:
    from humocap.io.bvh import frame_limit
    if not (np.all(np.isfinite(motion.rotations)) and np.all(np.isfinite(motion.root_positions))):
        return "loaded a motion with non-finite values"
    if len(motion) > frame_limit(motion.rotations.shape[1]):
        return f"loaded {len(motion)} frames, over the memory budget"
    return None


def _finite_keys(keys) -> str | None:
    """Key frames within the memory budget once interpolated, with finite poses."""
    from humocap.io.bvh import frame_limit
    if keys.n_frames > frame_limit(len(keys.skeleton)):
        return (f"loaded n_frames={keys.n_frames} for {len(keys.skeleton)} joints: interpolate() "
                f"would allocate {keys.n_frames * len(keys.skeleton) * 32 / 2**30:.3g} GiB, over "
                "the memory budget (bvh.MAX_MOTION_BYTES)")
    for f in keys.frames:
        pose = keys[f]
        if not (np.all(np.isfinite(pose.rotations)) and np.all(np.isfinite(pose.root_position))):
            return f"key {f} has non-finite values"
        targets = getattr(keys, "targets", None)
        if targets is not None and not all(np.isfinite(t.uv).all() for t in targets(f).values()):
            return f"key {f} has non-finite targets"
    return None


def _bvh_nest(depth: int) -> str:
    return "".join(f"JOINT n{k}\n{{\nOFFSET 0 1 0\n" for k in range(depth)) + "}\n" * depth


def targets() -> dict[str, Target]:
    """Every importer of humocap, by name: bvh, x3d, csv (on the humanoid) and keys (JSON)."""
    from humocap import Skeleton
    from humocap.io import bvh, hanim, keyframes, table
    humanoid = Skeleton.humanoid()
    return {
        "bvh": Target("bvh", ".bvh", lambda p: bvh.load(p), lambda r: _finite_motion(r[1]), _bvh_nest),
        "x3d": Target("x3d", ".x3d", lambda p: hanim.load_x3d(p), _finite_keys,
                      lambda d: "<Group>" * d + "</Group>" * d),
        "csv": Target("csv", ".csv", lambda p: table.load_csv(p, humanoid), _finite_motion,
                      lambda d: '"' + "1\n" * d + '"'),
        "keys": Target("keys", ".json", lambda p: keyframes.load(p), _finite_keys,
                       lambda d: '"notes": ' + "[" * d + "]" * d + ","),
    }


def _trimmed_bvh(path: Path, frames: int) -> bytes:
    """A real BVH file cut to its hierarchy and its first ``frames`` frames (fast to load)."""
    lines = path.read_bytes().split(b"\n")
    k = next(i for i, line in enumerate(lines) if line.strip().lower().startswith(b"frames:"))
    lines[k] = b"Frames: %d" % frames
    return b"\n".join(lines[:k + 2 + frames]) + b"\n"


def _without_euler(path: Path) -> bytes:
    """humocap's CSV without its (optional) Euler columns: a quaternion edited alone loads."""
    rows = [line.split(b",") for line in path.read_bytes().splitlines()]
    keep = [k for k, name in enumerate(rows[0]) if not name.endswith((b"_deg", b"_rad"))]
    return b"".join(b",".join(row[k] for k in keep) + b"\n" for row in rows)


def seeds(folder: str | os.PathLike) -> dict[str, list[Case]]:
    """Seed files by target: the real files of ../shared/data and files humocap writes
    (into ``folder``)."""
    from humocap import KeyframeSet, Pose, Skeleton
    from humocap.io import bvh, hanim, keyframes, table
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    sk = Skeleton.humanoid()
    rng = np.random.default_rng(7)
    keys = KeyframeSet(sk, 25.0, 40, notes="fuzz seed")
    for f in (0, 13, 39):
        keys.set(f, Pose.from_euler(sk, sk.offsets[0] + rng.normal(0, 0.1, 3),
                                    rng.uniform(-0.8, 0.8, (len(sk), 3))))
    motion = keys.interpolate("slerp")
    keys.set_target(13, "l_wrist", (320.5, 180.25))                 # version 2: targets and branches
    keys.set_target(13, "skull_vertex_pt", (300.0, 20.0), pinned=False)
    keys.set_branch(13, "l_elbow", "far")

    def written(name: str, save) -> Case:
        save(folder / name)
        return Case(name.replace(".", "_"), (folder / name).read_bytes())

    real_bvh = sorted((SHARED_DATA / "bvh").glob("*.bvh"))
    out = {
        "bvh": [Case(p.stem, _trimmed_bvh(p, 12)) for p in real_bvh]
        + [written("keys.bvh", lambda p: bvh.save(p, sk, motion))],
        "x3d": [Case(p.stem, p.read_bytes()) for p in sorted((SHARED_DATA / "hanim").glob("*.x3d"))]
        + [written("keys.x3d", lambda p: hanim.save_x3d(p, sk, keys=keys)),
           written("motion.x3d", lambda p: hanim.save_x3d(p, sk, motion))],
        "csv": [written("motion.csv", lambda p: table.save_csv(p, motion)),
                written("radians.csv", lambda p: table.save_csv(p, motion, degrees=False)),
                Case("quaternions_csv", _without_euler(folder / "motion.csv"))],
        "keys": [written("keys.humocap.json", lambda p: keyframes.save(keys, p))],
    }
    return out
