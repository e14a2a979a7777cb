"""Helper of tests/test_kill.py: a process that has imported humocap and forks key-file writers.

Reads commands on stdin, one per line, and answers on stdout:

* ``fork MODE PATH`` -> ``pid N``; the child opens ``PATH`` with a :class:`PoseSession`
  and prints ``ready N``, then edits frame 0's l_elbow back and forth, writing after each
  edit until it is killed: MODE ``autosave`` writes on the session's autosave thread
  (edit, then ``flush()``), MODE ``save`` with ``save()`` on its own thread (no autosave).
* ``reap N`` -> ``reaped N STATUS`` once child N has ended (the test kills it).

Forking spares each of the 200 writers the import of humocap (seconds on a loaded machine).
"""

from __future__ import annotations

import os
import sys
import time

from humocap.session import PoseSession

ANGLES = (-0.25, -0.75)          # radians: the two values frame 0's l_elbow takes in turn


def write_forever(mode: str, path: str) -> None:
    session = PoseSession.open(path, autosave=(mode == "autosave"))
    print(f"ready {os.getpid()}", flush=True)
    deadline = time.monotonic() + 20                 # never outlive a broken test
    i = 0
    while time.monotonic() < deadline:
        session.go_to(0)
        session.set_joint("l_elbow", [ANGLES[i % 2], 0.0, 0.0])
        if mode == "autosave":
            session.flush()
        else:
            session.save()
        i += 1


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
