"""200 SIGKILLs of key-file writers during save and autosave.

Every kill must leave the file old or new (it parses and equals one of the states the
writer writes), no temporary or lock file may outlive the next open, and a second editor
that had the file open before the writer started must be told of the writer's change
every time (and only then).  ``benchmarks/bench_kill.py`` runs the same campaign and
records its counts in ``benchmarks/RESULTS.md``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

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


def run_kill_campaign(work: Path, kills: int = KILLS, seed: int = 7) -> tuple[dict, float]:
    """Kill ``kills`` writers of a key file in ``work`` (see the module docstring); the counts
    and the wall time.  benchmarks/bench_kill.py runs it too and records the counts."""
    folder = work / "keys"
    folder.mkdir()
    path = folder / "k.humocap.json"
    ref = work / "ref.humocap.json"
    baseline().save(ref)
    valid = candidates(work, ref)
    assert len(valid) == 3
    rng = np.random.default_rng(seed)
    counts = dict(kills=0, torn=0, temps_seen_after_kill=0, temps_left_after_open=0, changed=0,
                  detected=0, missed=0, false_alarms=0)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    zygote = Zygote(env)
    started = time.monotonic()
    try:
        for i in range(kills):
            mode = ("autosave", "save", "plain")[i % 3]
            path.write_bytes(ref.read_bytes())
            before = path.read_bytes()
            other = PoseSession.open(path)                # the second editor, open all along
            pid = int(zygote.ask(f"fork {mode} {path}").split()[1])
            assert zygote.read() == f"ready {pid}"
            time.sleep(rng.uniform(0.0, 0.06))            # land anywhere in the writes that follow
            os.kill(pid, signal.SIGKILL)
            assert zygote.ask(f"reap {pid}").startswith(f"reaped {pid}")
            counts["kills"] += 1
            counts["temps_seen_after_kill"] += len(leftovers(folder, path.name))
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
    return counts, time.monotonic() - started


def test_200_kills_during_save_and_autosave(tmp_path):
    counts, _ = run_kill_campaign(tmp_path)
    assert counts["kills"] == KILLS
    assert counts["torn"] == 0, counts
    assert counts["temps_left_after_open"] == 0, counts
    assert counts["missed"] == 0 and counts["false_alarms"] == 0, counts
    assert counts["changed"] == KILLS, counts                 # every kill came after a write
    assert counts["temps_seen_after_kill"] >= 5, counts       # and some landed inside one
