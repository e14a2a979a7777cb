"""Benchmark: the editor's overlay export at this checkout against another revision, side by side.

The posing benchmark (bench_posing.py) measures the export against the encoder alone; on a
shared 2-core machine that ratio moves with the load. This one answers "did a change make
the export slower?" directly: the same clip and keys are exported by ``PoseEditor.export_video``
of both revisions, in fresh processes, alternately (old, new, old, new...), so both see the
same machine. The old revision is checked out into a temporary git worktree and imported
from there (``PYTHONPATH``); the environment (numpy, OpenCV, PyAV...) is this one.

Reports the median frames per second of each and their ratio new / old; the target is
``new / old >= 0.95`` (no regression beyond the noise of one run). ``--write`` replaces
this script's section of RESULTS.md::

    PYTHONPATH=. python benchmarks/bench_export_ab.py --old ecc2958^ [--view skeleton] [--rounds 5] [--write]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from results import machine_info, publish  # noqa: E402

SECTION = "## Overlay export: this checkout against an older revision (bench_export_ab.py)"
SIZE, FPS = (640, 480), 30.0

CHILD = textwrap.dedent("""
    import sys, time
    from humocap.widgets import PoseEditor
    clip, keys_path, out, view = sys.argv[1:5]
    editor = PoseEditor(clip, keys_path)
    editor.wait()
    t = time.perf_counter()
    editor.export_video(out, view=view, progress=False)
    seconds = time.perf_counter() - t
    print(len(editor.video), seconds)
    editor.close()
""")

MAKE = textwrap.dedent("""
    import sys
    from pathlib import Path
    import numpy as np
    from humocap import KeyframeSet, Pose, Skeleton
    sys.path.insert(0, sys.argv[4])
    from bench_posing import make_clip
    clip, keys_path, n = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    make_clip(clip, n, (640, 480))
    sk = Skeleton.humanoid()
    keys = KeyframeSet(sk, 30.0, n)
    rng = np.random.default_rng(5)
    for f in range(0, n, 18):
        keys.set(f, Pose.from_euler(sk, [0.0, 0.9, 0.0], rng.uniform(-0.4, 0.4, (len(sk), 3))))
    keys.save(keys_path)
""")


def run(tree: Path, *args: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.run([sys.executable, "-c", *args], env=env, capture_output=True, text=True,
                          check=True, timeout=1800).stdout


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--old", required=True, help="the git revision to compare with (e.g. ecc2958^)")
    parser.add_argument("--view", choices=("skeleton", "mesh"), default="skeleton")
    parser.add_argument("--frames", type=int, default=1400)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--write", action="store_true", help="write the results to RESULTS.md")
    args = parser.parse_args()
    old_rev = subprocess.run(["git", "rev-parse", "--short", args.old], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.strip()
    load_before = os.getloadavg()
    times: dict[str, list[float]] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory(prefix="humocap-export-ab-") as tmp:
        work = Path(tmp)
        old_tree = work / "old"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(old_tree), args.old], cwd=ROOT, check=True)
        try:
            clip, keys = work / "clip.mp4", work / "keys.humocap.json"
            run(ROOT, MAKE, str(clip), str(keys), str(args.frames), str(HERE))
            trees = {"old": old_tree, "new": ROOT}
            for r in range(args.rounds):
                for name in ("old", "new") if r % 2 == 0 else ("new", "old"):
                    copy = work / f"keys-{name}.humocap.json"     # each editor its own key file
                    copy.write_bytes(keys.read_bytes())
                    n, seconds = run(trees[name], CHILD, str(clip), str(copy), str(work / f"{name}.mp4"),
                                     args.view).split()
                    times[name].append(int(n) / float(seconds))
                    print(f"round {r + 1}: {name} {times[name][-1]:.0f} frames/s", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old_tree)], cwd=ROOT, check=False)
    old, new = statistics.median(times["old"]), statistics.median(times["new"])
    ratio = new / old
    failed = [] if ratio >= 0.95 else [f"export at {ratio:.2f}x the old revision's rate (target >= 0.95x)"]
    body = [
        f"Run {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}: `python benchmarks/bench_export_ab.py "
        f"--old {args.old} --view {args.view} --rounds {args.rounds}`.",
        "",
        f"Machine: {machine_info('see the posing section for versions')}; load average "
        f"{' / '.join(f'{x:.2f}' for x in load_before)} before, "
        f"{' / '.join(f'{x:.2f}' for x in os.getloadavg())} after (other work ran on the machine).",
        "",
        f"`PoseEditor.export_video(view={args.view!r})` of a {args.frames}-frame {SIZE[0]}x{SIZE[1]} MPEG-4 clip "
        f"with keys every 18 frames, in fresh processes, alternating old and new, {args.rounds} rounds each:",
        "",
        "| revision | frames/s, median | every round |",
        "|---|---:|---|",
        f"| {old_rev} (`{args.old}`) | {old:.0f} | {', '.join(f'{x:.0f}' for x in times['old'])} |",
        f"| this checkout | {new:.0f} | {', '.join(f'{x:.0f}' for x in times['new'])} |",
        "",
        f"new / old: **{ratio:.2f}×** (target ≥ 0.95×: {'PASS' if not failed else 'FAIL'}).",
    ]
    publish(SECTION, body, failed, args.write)
    return 0


if __name__ == "__main__":
    sys.exit(main())
