"""200 SIGKILLs of key-file writers during save and autosave.

Every kill must leave the file old or new (it parses and equals one of the states the
writer writes), no temporary or lock file may outlive the next open, and a second editor
that had the file open before the writer started must be told of the writer's change
every time (and only then).  With ``HUMOCAP_KILL_RESULTS`` set (to ``1`` or a file), the
counts are written to the section ``## Key files: kill test`` of ``benchmarks/RESULTS.md``.
"""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from humocap import KeyframeSet, Pose, Skeleton
from humocap.session import PoseSession, WriteConflict

KILLS = 200
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from kill_zygote import ANGLES  # noqa: E402


def baseline() -> KeyframeSet:
    rng = np.random.default_rng(7)
    sk = Skeleton.humanoid()
    keys = KeyframeSet(sk, fps=25, n_frames=400, notes="kill test")
    for f in range(0, 400, 40):
        keys.set(f, Pose.from_euler(sk, rng.normal(size=3), rng.uniform(-1, 1, (len(sk), 3))))
    return keys


def candidates(tmp: Path, base: Path) -> set[bytes]:
    """The files the writer can leave: the baseline and the two states it writes in turn."""
    out = {base.read_bytes()}
    scratch = tmp / "scratch.humocap.json"
    scratch.write_bytes(base.read_bytes())
    s = PoseSession.open(scratch, autosave=False)
    for angle in ANGLES:
        s.go_to(0)
        s.set_joint("l_elbow", [angle, 0.0, 0.0])
        s.save()
        out.add(scratch.read_bytes())
    s.close()
    scratch.unlink()
    return out


class Zygote:
    def __init__(self, env):
        self.proc = subprocess.Popen([sys.executable, str(HERE / "kill_zygote.py")], text=True, env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE)

    def ask(self, line: str) -> str:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return self.proc.stdout.readline().strip()

    def read(self) -> str:
        return self.proc.stdout.readline().strip()

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


def leftovers(folder: Path, name: str) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name != name)


def test_200_kills_during_save_and_autosave(tmp_path):
    folder = tmp_path / "keys"
    folder.mkdir()
    path = folder / "k.humocap.json"
    ref = tmp_path / "ref.humocap.json"
    baseline().save(ref)
    valid = candidates(tmp_path, ref)
    assert len(valid) == 3
    rng = np.random.default_rng(7)
    counts = dict(kills=0, torn=0, temps_seen_after_kill=0, temps_left_after_open=0, changed=0,
                  detected=0, missed=0, false_alarms=0)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    zygote = Zygote(env)
    started = time.monotonic()
    try:
        for i in range(KILLS):
            mode = "autosave" if i % 2 == 0 else "save"
            path.write_bytes(ref.read_bytes())
            before = path.read_bytes()
            other = PoseSession.open(path)                # the second editor, open all along
            pid = int(zygote.ask(f"fork {mode} {path}").split()[1])
            assert zygote.read() == f"ready {pid}"
            time.sleep(rng.uniform(0.0, 0.06))            # land anywhere in the write loop
            os.kill(pid, signal.SIGKILL)
            assert zygote.ask(f"reap {pid}").startswith(f"reaped {pid}")
            counts["kills"] += 1
            stray = leftovers(folder, path.name)
            counts["temps_seen_after_kill"] += len(stray)
            # the next open: the file is whole, old or new, and nothing else is left
            try:
                KeyframeSet.load(path)
                whole = path.read_bytes() in valid
            except Exception:
                whole = False
            counts["torn"] += not whole
            counts["temps_left_after_open"] += len(leftovers(folder, path.name))
            # the second editor writes: it must be stopped exactly when the writer changed the file
            changed = path.read_bytes() != before
            counts["changed"] += changed
            other.go_to(200)
            other.set_joint("r_knee", [-0.5, 0.0, 0.0])
            try:
                other.flush()
                conflict = False
            except WriteConflict:
                conflict = True
            counts["detected"] += changed and conflict
            counts["missed"] += changed and not conflict
            counts["false_alarms"] += conflict and not changed
            try:
                other.close()
            except WriteConflict:
                pass
    finally:
        zygote.close()
    seconds = time.monotonic() - started
    _publish(counts, seconds)
    assert counts["kills"] == KILLS
    assert counts["torn"] == 0, counts
    assert counts["temps_left_after_open"] == 0, counts
    assert counts["missed"] == 0 and counts["false_alarms"] == 0, counts
    assert counts["changed"] >= KILLS // 2, counts            # most kills came after a write
    assert counts["temps_seen_after_kill"] >= 5, counts       # and some landed inside one


def _publish(counts: dict, seconds: float) -> None:
    where = os.environ.get("HUMOCAP_KILL_RESULTS")
    if not where:
        return
    bench = HERE.parent / "benchmarks"
    spec = importlib.util.spec_from_file_location("humocap_benchmark_results", bench / "results.py")
    results = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(results)
    target = bench / "RESULTS.md" if where == "1" else Path(where)
    body = [
        f"Run {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by `HUMOCAP_KILL_RESULTS=1 pytest "
        "tests/test_kill.py` (CI runs the same test without writing this section).",
        "",
        f"Machine: {results.machine_info('numpy ' + np.__version__)}.",
        "",
        f"Workload: a 10-key file (400 frames, 16 joints); {KILLS} writers forked from one process "
        "that imported humocap, each a `PoseSession` that edits a key and writes in a loop (every "
        "second writer by its autosave thread, the others by `save()`), SIGKILLed after a random "
        "0-60 ms; a second `PoseSession`, open on the file since before the writer started, then "
        "edits and saves.",
        "",
        "| count | value |",
        "|---|---:|",
        f"| kills | {counts['kills']} |",
        f"| torn files (not parseable, or neither the old nor a new state) | {counts['torn']} |",
        f"| temp/lock files present right after a kill (the kill landed inside a write) | "
        f"{counts['temps_seen_after_kill']} |",
        f"| temp/lock files left after the next open | {counts['temps_left_after_open']} |",
        f"| kills after the writer had changed the file | {counts['changed']} |",
        f"| second editor: conflicts detected / missed / false alarms | {counts['detected']} / "
        f"{counts['missed']} / {counts['false_alarms']} |",
        f"| wall time | {seconds:.1f} s |",
    ]
    failed = [k for k in ("torn", "temps_left_after_open", "missed", "false_alarms") if counts[k]]
    results.publish("## Key files: kill test", body, failed, write=True, path=target)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
