"""Helper of tests/test_kill.py: a process that has imported humocap and forks key-file writers.

Reads commands on stdin, one per line, and answers on stdout:

* ``fork MODE PATH`` -> ``pid N``; the child opens ``PATH`` with a :class:`PoseSession`,
  edits frame 0's l_elbow back and forth and writes after each edit until it is killed,
  printing ``ready N`` after its first write (so that even on a loaded machine the
  kills land among writes, and the file has changed at least once): MODE ``autosave`` writes on
  the session's autosave thread
  (edit, then ``flush()``), MODE ``save`` with ``save()`` on its own thread (no autosave),
  MODE ``plain`` makes the same edits on a loaded ``KeyframeSet`` and saves it.
* ``reap N`` -> ``reaped N STATUS`` once child N has ended (the test kills it).

Forking spares each of the 200 writers the import of humocap (seconds on a loaded machine).
"""

from __future__ import annotations

import itertools
import os
import sys
import time

from humocap import KeyframeSet
from humocap.session import PoseSession

ANGLES = (-0.25, -0.75)          # radians: the two values frame 0's l_elbow takes in turn


def write_forever(mode: str, path: str) -> None:
    deadline = time.monotonic() + 20                 # never outlive a broken test
    if mode == "plain":                              # KeyframeSet.save, no session
        keys = KeyframeSet.load(path)
    else:
        session = PoseSession.open(path, autosave=(mode == "autosave"))
    for i in itertools.count():
        if mode == "plain":
            keys.set(0, keys[0].with_joint(keys.skeleton, "l_elbow", [ANGLES[i % 2], 0.0, 0.0]))
            keys.save(path)
        else:
            session.go_to(0)
            session.set_joint("l_elbow", [ANGLES[i % 2], 0.0, 0.0])
            if mode == "autosave":
                session.flush()
            else:
                session.save()
        if i == 0:                                   # the file has changed: kill me any time now
            print(f"ready {os.getpid()}", flush=True)
        if time.monotonic() > deadline:
            return


def main() -> None:
    for line in sys.stdin:
        cmd, *args = line.split()
        if cmd == "fork":
            pid = os.fork()
            if pid == 0:
                try:
                    write_forever(*args)
                finally:
                    os._exit(0)
            print(f"pid {pid}", flush=True)
        elif cmd == "reap":
            _, status = os.waitpid(int(args[0]), 0)
            print(f"reaped {args[0]} {status}", flush=True)


if __name__ == "__main__":
    main()
