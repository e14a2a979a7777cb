"""Shared test helpers: seeded randomness, quaternion strategies, double-cover-aware checks."""

from __future__ import annotations

import contextlib
import os
import signal
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

settings.register_profile("ci", max_examples=200, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=60, deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "dev")

#: ../shared/data beside the repository (tests may read it; the package never does)
SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.fail(f"real test data not found at {SHARED_DATA}: the tests need ../shared/data "
                    "beside the repository (CI provides it)")
    return SHARED_DATA


def random_quats(rng: np.random.Generator, *shape: int) -> np.ndarray:
    """Uniformly distributed unit quaternions (w, x, y, z) of shape (*shape, 4)."""
    q = rng.normal(size=shape + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_angle_np(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Independent geodesic angle via the dot product (fine away from 0 for tests)."""
    d = np.clip(np.abs(np.sum(np.asarray(q0) * np.asarray(q1), axis=-1)), 0.0, 1.0)
    return 2 * np.arccos(d)


def assert_quat_equal(a, b, atol: float = 1e-9) -> None:
    """Equal as rotations: q and -q are the same orientation."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (a.shape, b.shape)
    same = np.minimum(np.abs(a - b).max(axis=-1), np.abs(a + b).max(axis=-1))
    assert np.all(same <= atol), f"quaternions differ by up to {same.max():.3g} (atol {atol})"


finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
nonzero4 = arrays(np.float64, 4, elements=st.floats(-1, 1, allow_nan=False)).filter(
    lambda v: np.linalg.norm(v) > 1e-3)
quats = nonzero4.map(lambda v: v / np.linalg.norm(v))
unit_t = st.floats(0, 1, allow_nan=False)


@contextlib.contextmanager
def time_limit(seconds: float):
    """Fail instead of hanging (POSIX interval timer; no-op where there is none)."""
    if not hasattr(signal, "setitimer"):
        yield
        return

    def expire(signum, frame):
        raise TimeoutError(f"took longer than {seconds} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


# ----------------------------------------------------------------------------- time per test group
#: Set to a Markdown file (CI: benchmarks/RESULTS.md) to record the time per test group there.
TIMES_ENV = "HUMOCAP_TEST_TIMES"
#: Seconds the set-up before the tests took (``.ci/run`` measures it), for the record's total.
SETUP_ENV = "HUMOCAP_CI_SETUP_S"
TIMES_SECTION = "## CI: time per test group"
#: per group: seconds, tests, passed, failed, skipped (this process's run; see pytest_configure)
_times: dict = {}


def group_of(nodeid: str) -> str:
    """The group a test belongs to: its file under ``tests/`` (``browser/`` files each on their own)."""
    path = nodeid.split("::", 1)[0]
    return path[len("tests/"):] if path.startswith("tests/") else path


def pytest_configure(config: pytest.Config) -> None:
    import time
    _times.clear()
    _times.update(groups={}, start=time.monotonic())


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if not _times:
        return
    group = _times["groups"].setdefault(group_of(report.nodeid),
                                       {"seconds": 0.0, "tests": 0, "passed": 0, "failed": 0, "skipped": 0})
    group["seconds"] += report.duration            # setup + call + teardown, each reported
    if report.when == "call" or (report.when == "setup" and not report.passed):
        group["tests"] += 1
        group["passed" if report.passed else "failed" if report.failed else "skipped"] += 1
    elif report.when == "teardown" and report.failed:
        group["failed"] += 1


def times_table(groups: dict, wall_s: float, setup_s: float | None) -> list[str]:
    """The record: one row per group, slowest first, then the totals."""
    rows = sorted(groups.items(), key=lambda kv: -kv[1]["seconds"])
    total = sum(g["seconds"] for g in groups.values())
    out = ["| test group | tests | passed | failed | skipped | seconds | share |",
           "|---|---:|---:|---:|---:|---:|---:|"]
    for name, g in rows:
        out.append(f"| `{name}` | {g['tests']} | {g['passed']} | {g['failed']} | {g['skipped']} | "
                   f"{g['seconds']:.1f} | {100 * g['seconds'] / max(total, 1e-9):.1f}% |")
    n = {k: sum(g[k] for g in groups.values()) for k in ("tests", "passed", "failed", "skipped")}
    out.append(f"| **all** | {n['tests']} | {n['passed']} | {n['failed']} | {n['skipped']} | {total:.1f} | 100% |")
    out.append("")
    line = f"Tests: {wall_s / 60:.1f} min wall clock ({total:.0f} s in tests' setup, call and teardown)"
    if setup_s is not None:
        line += (f"; set-up from nothing (`scripts/setup.sh --test`): {setup_s / 60:.1f} min; "
                 f"whole CI run: {(setup_s + wall_s) / 60:.1f} min (limit 30 min)")
    out.append(line + ".")
    return out


def pytest_terminal_summary(terminalreporter, exitstatus, config: pytest.Config) -> None:
    import time

    times = _times
    if not times or not times["groups"]:
        return
    wall = time.monotonic() - times["start"]
    path = os.environ.get(TIMES_ENV)
    if not path and len(times["groups"]) < 5:
        return
    setup_s = None
    if os.environ.get(SETUP_ENV):
        try:
            setup_s = float(os.environ[SETUP_ENV])
        except ValueError:
            terminalreporter.write_line(f"{SETUP_ENV}={os.environ[SETUP_ENV]!r} is not a number of seconds")
    table = times_table(times["groups"], wall, setup_s)
    terminalreporter.section("time per test group")
    for line in table:
        terminalreporter.write_line(line)
    if not path:
        return
    import importlib.util
    spec = importlib.util.spec_from_file_location(
        "humocap_benchmark_results", Path(__file__).resolve().parents[1] / "benchmarks" / "results.py")
    results = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(results)
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    args = " ".join(config.invocation_params.args) or "(the whole suite)"
    body = [f"Run {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}: `python -m pytest {args}` "
            f"(exit status {int(exitstatus)}), recorded by tests/conftest.py because {TIMES_ENV} was set "
            "(`.ci/run` sets it).", "",
            results.machine_info(f"pytest {pytest.__version__}")
            + (f"; load average at the end {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f}" if load else "")
            + ".", ""] + table
    results.write_results_section(Path(path), TIMES_SECTION, body)
    terminalreporter.write_line(f"wrote {TIMES_SECTION!r} to {path}")


def opencv_projection(camera, points) -> np.ndarray:
    """Pixels of world points by OpenCV's own pinhole model (no distortion): the reference
    that humocap's ``Camera.project`` is checked against."""
    import cv2

    rvec, _ = cv2.Rodrigues(np.asarray(camera.rotation))
    uv, _ = cv2.projectPoints(np.asarray(points, np.float64).reshape(-1, 1, 3), rvec,
                              np.asarray(camera.translation, np.float64), camera.intrinsic_matrix, None)
    return uv.reshape(-1, 2)


def write_gradient_clip(path, n_frames: int, size=(320, 240), fps: float = 20):
    """A small MPEG-4 clip whose gradient changes every frame (each frame tells itself apart),
    for the editor's tests; returns ``path``."""
    from humocap.video import write_video

    y, x = np.mgrid[0:size[1], 0:size[0]]
    frames = [np.dstack([(x + 4 * i) % 256, y % 256, np.full_like(x, 60 + 4 * i)]).astype(np.uint8)
              for i in range(n_frames)]
    write_video(path, frames, fps=fps)
    return path


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A 20-frame 320×240 gradient clip (:func:`write_gradient_clip`) for the editor's tests;
    a test module may define its own ``clip``."""
    return write_gradient_clip(tmp_path_factory.mktemp("clip") / "clip.mp4", 20)


@pytest.fixture
def editor(clip, tmp_path):
    """A ``PoseEditor`` on ``clip`` with a 160 px wide view and a key file of its own, closed after."""
    from humocap.widgets import PoseEditor

    ed = PoseEditor(clip, tmp_path / "keys.humocap.json", max_width=160)
    ed.wait()
    yield ed
    ed.close()


@pytest.fixture(scope="module")
def street_video(shared_data):
    """The shared street clip (1280×720, 205 frames) open as a VideoSource."""
    from humocap.video import VideoSource

    with VideoSource(shared_data / "video" / "openpose_examples_media_video.avi") as video:
        yield video


@pytest.fixture
def street_editor(street_video, tmp_path):
    """A ``PoseEditor`` on the street clip (a 320 px view, the video alone: the tests look at
    keys, not renders) with a key file of its own, closed after."""
    from humocap.widgets import PoseEditor

    editor = PoseEditor(street_video, tmp_path / "street.humocap.json", max_width=320)
    editor.view_picker.value = "video"
    editor.wait()
    yield editor
    editor.close()
