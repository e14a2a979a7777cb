"""humocap.plots: the figures build and label themselves, and the numbers they teach hold."""

from __future__ import annotations

import ast
import subprocess
import sys
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import humocap.plots as hp  # noqa: E402
from humocap import HumocapError, KeyframeSet, Pose, Skeleton  # noqa: E402
from humocap.interpolation import METHODS  # noqa: E402
from humocap.rotations import (  # noqa: E402
    EULER_ORDERS,
    continuous_euler,  # noqa: E402
    quat_angle,
    quat_from_axis_angle,
    quat_from_euler,
)
from humocap.study import ClipResult, ClipStudy, MethodResult, StudyResult  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

FPS = 24.0


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def sk() -> Skeleton:
    return Skeleton.humanoid()


def keyed(sk, joint, *angles_deg, step=48, entered=True) -> KeyframeSet:
    """A KeyframeSet with keys every ``step`` frames setting ``joint`` to Euler angles (deg)."""
    keys = KeyframeSet(sk, fps=FPS, n_frames=step * (len(angles_deg) - 1) + 1)
    for k, e in enumerate(angles_deg):
        pose = Pose.rest(sk).with_joint(sk, joint, e, degrees=True)
        keys.set(k * step, pose if entered else Pose(pose.root_position, pose.rotations))
    return keys


@pytest.fixture(scope="module")
def elbow(sk) -> KeyframeSet:
    """The 90° pair: elbow from rest to bent 90° about X over 48 frames (2 s)."""
    return keyed(sk, "l_elbow", [0, 0, 0], [-90, 0, 0])


@pytest.fixture(scope="module")
def shoulder(sk) -> KeyframeSet:
    """Several keys, three axes at once."""
    return keyed(sk, "l_shoulder", [0, 0, 0], [-60, 20, 70], [-120, 40, 10], [-30, -10, 40], step=24)


# ----------------------------------------------------------------------------- packaging
def test_import_humocap_leaves_plots_and_matplotlib_unloaded():
    code = "import sys, humocap; print('humocap.plots' in sys.modules, 'matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_flow_and_study_draw_nothing_until_asked():
    code = ("import sys, humocap.flow, humocap.study; humocap.flow.contact_sheet; "
            "print('humocap.plots' in sys.modules, 'matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_matplotlib_is_imported_only_in_the_plots_package():
    importers = set()
    for path in (ROOT / "humocap").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level
                     else [])
            if any(n == "matplotlib" or n.startswith("matplotlib.") for n in names):
                importers.add(path.relative_to(ROOT / "humocap").parts[0])
    assert importers == {"plots"}


# ----------------------------------------------------------------------------- teaching numbers
def test_90_degree_pair_slerp_speed_is_constant_nlerp_speed_is_not(elbow):
    d = hp.angular_speed_data(elbow, "l_elbow")
    slerp, nlerp = d.column("slerp", "angular speed"), d.column("nlerp", "angular speed")
    assert np.ptp(slerp) < 1e-9
    np.testing.assert_allclose(slerp, 45.0, atol=1e-9)        # 90° in 2 s
    assert np.ptp(nlerp) > 6                                   # 40.8 … 47.5 deg/s
    mid = len(nlerp) // 2
    assert nlerp[0] < slerp[0] < nlerp[mid]                    # slow at the ends, fast in the middle
    np.testing.assert_allclose(nlerp, nlerp[::-1], atol=1e-9)  # symmetric about the middle
    np.testing.assert_allclose(d.x, np.arange(48) + 0.5)


def test_90_degree_pair_nlerp_lags_slerp_at_a_quarter(elbow):
    d = hp.joint_angles_data(elbow, "l_elbow", ["nlerp", "slerp"])
    assert d.panels == ("X", "Y", "Z", "angle from rest")
    assert round(d.column("nlerp", "angle from rest")[12], 3) == 21.598
    assert round(d.column("slerp", "angle from rest")[12], 3) == 22.5
    np.testing.assert_allclose(d.column("slerp", "X"), -90 * np.arange(49) / 48, atol=1e-9)
    np.testing.assert_allclose(d.column("slerp", "Y"), 0, atol=1e-9)


def test_three_axis_move_euler_lerp_path_is_longer_than_the_geodesic(shoulder):
    table = hp.interpolation_table(shoulder, "l_shoulder")
    assert len(table) == 3 * len(METHODS)
    for row in table.where(method="euler"):
        assert row["path_deg"] > row["geodesic_deg"] + 1.0
    for row in table.where(method="slerp"):
        assert row["path_deg"] == pytest.approx(row["geodesic_deg"], abs=1e-9)
        assert row["speed_ratio"] == pytest.approx(1.0, abs=1e-9)
    first = table.where(start=0, method="euler")[0]
    assert first["geodesic_deg"] == pytest.approx(83.091, abs=1e-3)
    assert first["path_deg"] == pytest.approx(86.166, abs=1e-3)
    # the same through the speed plot's data: the area under the speed curve is the path
    d = hp.angular_speed_data(shoulder, "l_shoulder", "euler")
    assert np.sum(d.column("euler", "angular speed")[:24]) / FPS == pytest.approx(first["path_deg"])


def test_slerp_speed_jumps_at_keys_and_the_spline_does_not(shoulder):
    d = hp.angular_speed_data(shoulder, "l_shoulder", ["slerp", "spline"])
    jump = {m: abs(d.column(m, "angular speed")[24] - d.column(m, "angular speed")[23]) for m in d.y}
    assert jump["slerp"] > 20                       # deg/s, in one frame
    assert jump["spline"] < jump["slerp"] / 3       # C¹: only the frame-to-frame change
    within = np.diff(d.column("slerp", "angular speed")[:24])
    assert np.abs(within).max() < 1e-9


def test_near_gimbal_lock_euler_lerp_detours_threefold(sk):
    keys = keyed(sk, "l_shoulder", [-90, 60, 90], [90, 100, -90])
    row = {r["method"]: r for r in hp.interpolation_table(keys)}
    assert row["slerp"]["geodesic_deg"] == pytest.approx(20.0, abs=1e-9)
    assert row["euler"]["path_deg"] > 2.9 * row["euler"]["geodesic_deg"]
    assert row["euler"]["speed_ratio"] > 2.5
    # Euler lerp is straight in the Euler panels, even through gimbal lock (Y = 90° at frame 36)
    with pytest.warns(UserWarning, match="gimbal lock in Euler order XYZ"):
        d = hp.joint_angles_data(keys, "l_shoulder", "euler")
    t = np.arange(49) / 48
    for axis, (a, b) in zip("XYZ", [(-90, 90), (60, 100), (90, -90)], strict=True):
        np.testing.assert_allclose(d.column("euler", axis), a + (b - a) * t, atol=1e-9)


def about(sk, joint, axis, deg):
    """Euler angles (degrees, the joint's own order) of a turn about one axis."""
    e = [0.0, 0.0, 0.0]
    e[sk.euler_orders[sk.index(joint)].index(axis)] = deg
    return e


def test_a_dialled_270_degree_turn_reads_0_to_270_and_slerp_goes_minus_90(sk):
    keys = keyed(sk, "HumanoidRoot", [0, 0, 0], about(sk, "HumanoidRoot", "Y", 270))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)   # with Y in the middle: gimbal lock at -90°
        d = hp.joint_angles_data(keys, "HumanoidRoot", ["euler", "slerp"])
    np.testing.assert_allclose(d.column("euler", "Y"), np.linspace(0, 270, 49), atol=1e-9)
    np.testing.assert_allclose(d.column("slerp", "Y"), np.linspace(0, -90, 49), atol=1e-9)
    table = hp.interpolation_table(keys, "HumanoidRoot")
    assert table.where(method="euler")[0]["path_deg"] == pytest.approx(270)
    assert table.where(method="slerp")[0]["path_deg"] == pytest.approx(90)


def test_quaternion_slice_numbers():
    s = hp.quaternion_slice_data([1, 0, 0, 0], quat_from_axis_angle([0, 0, 1], np.pi / 2))
    np.testing.assert_allclose(s.t, np.linspace(0, 1, 9))
    assert np.degrees(s.omega) == pytest.approx(45.0)
    assert round(s.nlerp_deg[2], 3) == 21.598 and round(s.slerp_deg[2], 3) == 22.5
    np.testing.assert_allclose(np.diff(s.slerp_deg), 11.25)                 # even steps
    assert np.ptp(np.diff(s.nlerp_deg)) > 1                                  # uneven steps
    np.testing.assert_allclose(np.linalg.norm(s.nlerp, axis=1), 1)
    assert np.all(np.linalg.norm(s.chord[1:-1], axis=1) < 1)                # inside the circle
    assert not s.flipped


def test_quaternion_slice_takes_the_shortest_path_through_minus_q1():
    q270 = quat_from_axis_angle([0, 0, 1], np.radians(270))
    s = hp.quaternion_slice_data([1, 0, 0, 0], q270, [0.5])
    assert s.flipped and np.degrees(s.omega) == pytest.approx(45.0)
    assert s.slerp_deg[0] == pytest.approx(45.0)            # half of the 90° short way
    long = hp.quaternion_slice_data([1, 0, 0, 0], q270, [0.5], shortest_path=False)
    assert not long.flipped and long.slerp_deg[0] == pytest.approx(135.0)


def test_sphere_path_of_the_elbow_is_a_quarter_circle(elbow):
    p = hp.sphere_path_data(elbow, "l_elbow")
    np.testing.assert_allclose(p.bone, [0, -1, 0], atol=1e-12)             # forearm hangs down
    np.testing.assert_allclose(p.keys, [[0, -1, 0], [0, 0, 1]], atol=1e-12)  # … then points forward
    for label, pts in p.points.items():
        np.testing.assert_allclose(np.linalg.norm(pts, axis=1), 1)
        assert p.length_deg(label) == pytest.approx(90.0, abs=1e-6)


def test_continuous_euler_recovers_a_smooth_path_in_every_order(rng):
    t = np.linspace(0, 1, 300)[:, None]
    for order in EULER_ORDERS:
        e = rng.uniform(-3, 3, 3) + rng.uniform(-4, 4, 3) * t   # through ±90° / 0° and past ±180°
        back = continuous_euler(quat_from_euler(e, order), order, e[0])
        np.testing.assert_allclose(back, e, atol=1e-8, err_msg=order)


# ----------------------------------------------------------------------------- figures
def legend_labels(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_joint_angles_figure_has_panels_titles_labels_and_a_legend(elbow):
    fig = hp.plot_joint_angles(elbow, "l_elbow")
    axes = fig.axes
    assert [a.get_title() for a in axes] == ["l_elbow: X", "l_elbow: Y", "l_elbow: Z",
                                             "l_elbow: angle from rest"]
    assert all(a.get_xlabel() == "frame" and a.get_ylabel() == "angle (deg)" for a in axes)
    assert legend_labels(axes[-1]) == list(METHODS) + ["keys"]
    # it draws its data
    d = hp.joint_angles_data(elbow, "l_elbow")
    nlerp_line = next(line for line in axes[3].lines if line.get_label() == "nlerp")
    np.testing.assert_allclose(nlerp_line.get_ydata(), d.column("nlerp", "angle from rest"))


def test_angular_speed_figure_for_two_joints(shoulder):
    fig = hp.plot_angular_speed(shoulder, ["l_shoulder", "l_elbow"], ["nlerp", "slerp"])
    assert [a.get_title() for a in fig.axes] == ["l_shoulder: angular speed", "l_elbow: angular speed"]
    assert fig.axes[0].get_ylabel() == "speed (deg/s)"
    assert fig.axes[0].get_ylim()[0] == 0
    assert legend_labels(fig.axes[0]) == ["nlerp", "slerp", "keys"]


def test_ax_is_honoured(elbow):
    fig, axes = plt.subplots(2, 4)
    assert hp.plot_joint_angles(elbow, "l_elbow", ax=axes[1]) is fig
    assert len(axes[1, 0].lines) > 0 and len(axes[0, 0].lines) == 0
    fig2, ax = plt.subplots()
    assert hp.plot_angular_speed(elbow, 11, "slerp", ax=ax) is fig2
    assert ax.get_title() == "l_elbow: angular speed"
    assert hp.plot_quaternion_slice([1, 0, 0, 0], [0, 1, 0, 0], ax=ax) is fig2
    fig3 = plt.figure()
    ax3 = fig3.add_subplot(projection="3d")
    assert hp.plot_sphere_path(elbow, "l_elbow", ax=ax3) is fig3
    fig4 = plt.figure()
    assert hp.plot_sphere_path(elbow, ["l_elbow", "l_shoulder"], fig=fig4) is fig4
    assert len(fig4.axes) == 2 and all(a.name == "3d" for a in fig4.axes)


def test_sphere_and_slice_figures_are_titled_and_labelled(elbow):
    fig = hp.plot_sphere_path(elbow, "l_elbow", ["nlerp", "slerp"])
    ax = fig.axes[0]
    assert ax.name == "3d" and ax.get_title().startswith("l_elbow: segment direction")
    assert legend_labels(ax) == ["nlerp (90.0°)", "slerp (90.0°)", "keys"]
    assert {t.get_text() for t in ax.texts} == {"x (left)", "y (up)", "z (forward)"}
    fig = hp.plot_quaternion_slice([1, 0, 0, 0], quat_from_axis_angle([1, 0, 0], np.radians(270)),
                                   full_circle=True)
    ax = fig.axes[0]
    assert "Ω = 45.0°" in ax.get_title() and "−q1" in ax.get_title()
    assert ax.get_xlabel() == "along q0"
    assert {"slerp: the arc", "nlerp, equal steps of t"} <= set(legend_labels(ax))
    assert {"q0", "−q1", "q1 (as given)", "−q0 (same rotation)", "t=0.5"} <= {t.get_text() for t in ax.texts}
    assert "nlerp: the chord (1−t)·q0 + t·−q1" in legend_labels(ax)


def test_wrong_axes_are_refused_clearly(elbow):
    _, ax = plt.subplots()
    with pytest.raises(HumocapError, match=r"ax: expected 4 matplotlib Axes"):
        hp.plot_joint_angles(elbow, "l_elbow", ax=ax)
    with pytest.raises(HumocapError, match=r"ax: expected 3D axes"):
        hp.plot_sphere_path(elbow, "l_elbow", ax=ax)


# ----------------------------------------------------------------------------- sources
def test_a_motion_is_drawn_as_it_is(elbow):
    motion = elbow.interpolate("slerp")
    d = hp.angular_speed_data(motion, "l_elbow")
    assert tuple(d.y) == ("motion",) and len(d.key_frames) == 0
    np.testing.assert_allclose(d.column("motion", "angular speed"), 45.0, atol=1e-9)
    fig = hp.plot_joint_angles(motion, "l_elbow")
    assert legend_labels(fig.axes[-1]) == ["motion"]
    (row,) = hp.interpolation_table(motion)
    assert (row["start"], row["end"], row["method"]) == (0, 48, "motion")
    assert row["path_deg"] == pytest.approx(90.0)


def test_a_motion_rekeyed_at_frames_compares_methods_with_itself(elbow):
    motion = elbow.interpolate("nlerp")
    d = hp.angular_speed_data(motion, "l_elbow", ["slerp", "nlerp"], key_frames=[0, 48])
    assert tuple(d.y) == ("motion", "slerp", "nlerp")
    np.testing.assert_allclose(d.column("nlerp", "angular speed"), d.column("motion", "angular speed"),
                               atol=1e-9)
    assert np.ptp(d.column("slerp", "angular speed")) < 1e-9
    table = hp.interpolation_table(motion, key_frames=[0, 24, 48], methods="slerp")
    assert [(r["start"], r["method"]) for r in table] == [(0, "motion"), (0, "slerp"),
                                                          (24, "motion"), (24, "slerp")]
    assert len(hp.plot_sphere_path(motion, "l_elbow", key_frames=[0, 48]).axes) == 1


def test_table_picks_moving_joints_and_renders_markdown(elbow):
    table = hp.interpolation_table(elbow)
    assert {r["joint"] for r in table} == {"l_elbow"}
    assert [r["method"] for r in table] == list(METHODS)
    md = table.to_markdown()
    lines = md.splitlines()
    assert lines[0] == "| joint | keys | method | geodesic (deg) | path (deg) | max/min speed |"
    assert len(lines) == 2 + len(METHODS)
    assert "| l_elbow | 0–48 | nlerp | 90.000 | 90.000 | 1.164 |" in lines
    assert table._repr_markdown_() == md
    still = hp.interpolation_table(elbow, "l_knee", "slerp")
    assert np.isnan(still[0]["speed_ratio"]) and "| – |" in still.to_markdown()


def test_keys_without_entered_angles_work_too(sk):
    keys = keyed(sk, "l_shoulder", [0, 0, 0], [-60, 20, 70], entered=False)
    d = hp.joint_angles_data(keys, "l_shoulder", "euler")
    np.testing.assert_allclose(d.column("euler", "Z"), np.linspace(0, 70, 49), atol=1e-9)


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize("call, match", [
    (lambda k: hp.plot_joint_angles(k, "l_elbo"), r"unknown joint 'l_elbo'; joints are HumanoidRoot"),
    (lambda k: hp.angular_speed_data(k, 16), r"joint: index 16 is out of range for 16 joints"),
    (lambda k: hp.plot_angular_speed(k, 2.5), r"joint: expected a joint name, an index or a list of them, got 2.5"),
    (lambda k: hp.plot_angular_speed(k, []), r"joint: no joints given"),
    (lambda k: hp.plot_angular_speed(k, "l_elbow", ["slerp", "squad"]),
     r"methods: expected some of euler, axis_angle, nlerp, slerp, spline, got \['slerp', 'squad'\]"),
    (lambda k: hp.interpolation_table(k, methods=[]), r"methods: expected some of"),
    (lambda k: hp.plot_joint_angles(k.interpolate("slerp"), "l_elbow", "slerp"),
     r"a Motion has no keys; pass key_frames="),
    (lambda k: hp.sphere_path_data(k.interpolate("slerp"), "l_elbow", key_frames=[3]),
     r"key_frames: expected at least two whole frame indices"),
    (lambda k: hp.trajectories(k, "l_elbow", key_frames=[0, 48]), r"a KeyframeSet has its own keys"),
    (lambda k: hp.plot_joint_angles("keys.humocap.json", "l_elbow"),
     r"source: expected a KeyframeSet or a Motion, got str"),
    (lambda k: hp.interpolation_table(None), r"source: expected a KeyframeSet or a Motion, got NoneType"),
    (lambda k: hp.interpolation_table(k).where(speed=1), r"where: unknown column"),
    (lambda k: hp.quaternion_slice_data([1, 0, 0, 0], [-1, 0, 0, 0]), r"there is no plane to draw"),
    (lambda k: hp.plot_quaternion_slice([[1, 0, 0, 0]], [0, 1, 0, 0]), r"expected single quaternions"),
])
def test_errors_are_clear(elbow, call, match):
    with pytest.raises(HumocapError, match=match):
        call(elbow)


def test_a_keyframe_set_without_keys_says_so(sk):
    with pytest.raises(HumocapError, match="has no keys yet"):
        hp.plot_angular_speed(KeyframeSet(sk, fps=FPS, n_frames=10), "l_elbow")


def test_trajectories_hold_every_label(elbow):
    tr = hp.trajectories(elbow, "l_elbow")
    assert tr.labels == METHODS and tr.order == "XYZ" and tr.fps == FPS
    np.testing.assert_array_equal(tr.key_frames, [0, 48])
    for q in tr.quats.values():
        assert q.shape == (49, 4)
        assert quat_angle(q[48], elbow[48].rotations[11]) < 1e-9


# ----------------------------------------------------------------------------- the study's figure
def study_result(clips: list[tuple[str, float, dict[int, dict[str, float]]]]) -> StudyResult:
    """A StudyResult with given mean errors: per clip (name, fps, {N: {method: mean}});
    the worst error is 10 times the mean."""
    out = []
    for name, fps, by in clips:
        cs = ClipStudy(name, f"{name}.bvh", fps, 100, 3, ())
        for n, means in by.items():
            ms = {m: MethodResult(m, x, 5 * x, 10 * x, "j1", 0, 0.0, 0.0, 0.0, 0.0, 0.0)
                  for m, x in means.items()}
            cs.by_every[n] = ClipResult(name, fps, 100, 3, n, 100 // n + 1, (), 0.0, ms)
        out.append(cs)
    return StudyResult(out, (6, 18), ("slerp", "euler"), (), None, True, headline_every=18)


def test_plot_error_vs_n_draws_one_panel_per_clip_and_one_line_per_method():
    result = study_result([("walk", 120.0, {6: {"slerp": 1.0, "euler": 2.0}, 18: {"slerp": 3.0, "euler": 4.5}}),
                           ("walk@30fps", 30.0, {6: {"slerp": 5.0, "euler": 6.0}, 18: {"slerp": 7.0, "euler": 8.0}}),
                           ("cart", 119.88, {6: {"slerp": 0.5, "euler": 0.25}, 18: {"slerp": 1.5, "euler": 2.5}}),
                           ("dab", 30.0, {6: {"slerp": 9.0, "euler": 9.5}, 18: {"slerp": 10.0, "euler": 11.0}})])
    fig = hp.plot_error_vs_n(result, "max_rot_deg")
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(fig.axes) == 6 and len(shown) == 4                    # 2 rows of 3, two hidden
    assert [ax.get_title() for ax in shown] == ["walk (120 fps)", "walk@30fps (30 fps)",
                                                "cart (119.88 fps)", "dab (30 fps)"]
    walk = {line.get_label(): list(line.get_ydata()) for line in shown[0].lines
            if not line.get_label().startswith("_")}
    assert walk == {"slerp": [10.0, 30.0], "euler": [20.0, 45.0]}     # max = 10 x mean
    assert list(shown[0].lines[0].get_xdata()) == [6, 18]
    grey = [line for line in shown[0].lines if line.get_label().startswith("_")]
    assert [list(g.get_xdata()) for g in grey] == [[18, 18]]          # the headline N
    assert shown[0].get_ylabel() == "max rot deg"
    one = hp.plot_error_vs_n(result, clips=["dab"])
    assert [ax.get_title() for ax in one.axes if ax.get_visible()] == ["dab (30 fps)"]
    assert [list(line.get_ydata()) for line in one.axes[0].lines[:2]] == [[9.0, 10.0], [9.5, 11.0]]
