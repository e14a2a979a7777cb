"""Figures that compare the interpolation methods: joint angles, angular speed, the path on
the sphere, and the 4D picture of nlerp versus slerp (matplotlib).

Each figure draws exactly the arrays of its companion ``*_data`` function in
:mod:`humocap.plots.trajectories` (sources, units and conventions are written there):
frames on the x axes, degrees and degrees per second on the y axes.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..errors import HumocapError
from .trajectories import (
    MOTION,
    Curves,
    Source,
    SpherePath,
    joint_trajectories,
    quaternion_slice_data,
)

__all__ = ["plot_angular_speed", "plot_joint_angles", "plot_quaternion_slice", "plot_sphere_path"]

# One look per method, the same in every figure.  Spline and slerp coincide for a turn about
# one axis at constant speed, so the spline is dashed to show both.
_STYLE = {
    "euler": {"color": "tab:red", "ls": "-"},
    "axis_angle": {"color": "tab:orange", "ls": "-."},
    "nlerp": {"color": "tab:purple", "ls": "-"},
    "slerp": {"color": "tab:blue", "ls": "-"},
    "spline": {"color": "tab:green", "ls": "--"},
    MOTION: {"color": "0.2", "ls": ":"},
}


def _panels(ax, nrows: int, ncols: int, *, figsize, fig=None,
            projection: str | None = None) -> tuple[Figure, np.ndarray]:
    """The figure and a (nrows, ncols) array of axes: new, added to ``fig``, or the given ``ax``."""
    n = nrows * ncols
    if ax is None:
        if fig is None:
            fig = plt.figure(figsize=figsize, layout="constrained")
        kw = {"projection": projection} if projection else {}
        axes = np.array([fig.add_subplot(nrows, ncols, i + 1, **kw) for i in range(n)], dtype=object)
        return fig, axes.reshape(nrows, ncols)
    axes = np.empty(1, dtype=object)
    axes[0] = ax
    if not isinstance(ax, Axes):
        axes = np.array(list(np.ravel(np.array(ax, dtype=object))), dtype=object)
    if axes.size != n or not all(isinstance(a, Axes) for a in axes):
        raise HumocapError(f"ax: expected {n} matplotlib Axes ({nrows} × {ncols}: one per joint and "
                           f"panel), got {ax!r}")
    if projection == "3d" and not all(a.name == "3d" for a in axes):
        raise HumocapError("ax: expected 3D axes, e.g. fig.add_subplot(projection='3d')")
    return axes[0].figure, axes.reshape(nrows, ncols)


def _style(label: str) -> dict:
    return _STYLE.get(label, {})


def _draw_curves(curves: Curves, row: np.ndarray) -> None:
    """Draw one joint's curves, a panel per column, in one row of axes; legend on the last."""
    at_keys = np.isin(curves.x, curves.key_frames)
    for p, (ax, panel) in enumerate(zip(row, curves.panels)):
        for f in curves.key_frames:
            ax.axvline(f, color="0.85", lw=0.8, zorder=0)
        for label, y in curves.y.items():
            ax.plot(curves.x, y[:, p], label=label, lw=1.6, **_style(label))
        if at_keys.any():
            first = next(iter(curves.y.values()))
            ax.plot(curves.x[at_keys], first[at_keys, p], "o", color="k", ms=4, zorder=3, label="keys")
        elif len(curves.key_frames):
            ax.plot([], [], color="0.85", lw=0.8, label="keys")
        ax.set(title=f"{curves.joint}: {panel}", xlabel=curves.xlabel, ylabel=curves.ylabel)
        if curves.ymin is not None:
            ax.set_ylim(bottom=curves.ymin)
        ax.grid(alpha=0.3)
    row[-1].legend(fontsize="small")


def _plot_curves(curves: list[Curves], ax, width: float, height: float) -> Figure:
    ncols = len(curves[0].panels)
    fig, axes = _panels(ax, len(curves), ncols, figsize=(width * ncols, height * len(curves)))
    for c, row in zip(curves, axes):
        _draw_curves(c, row)
    return fig


def plot_joint_angles(source: Source, joint, methods: Sequence[str] | str | None = None, *,
                      key_frames: npt.ArrayLike | None = None, ax=None) -> Figure:
    """Joint angles over the frames, per method: the Euler components and the angle from rest.

    Euler lerp draws straight lines in the Euler panels (it is linear in them) but bends the
    angle from rest; the quaternion methods do the opposite for a turn about one axis.

    Parameters
    ----------
    source, methods, key_frames
        As for :func:`~humocap.plots.trajectories.trajectories`.
    joint : str, int or sequence of them
        One row of four panels per joint.
    ax : Axes or array of Axes, optional
        Four axes per joint (rows of X/Y/Z-in-the-joint's-order, angle from rest); default
        a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        Draws :func:`joint_angles_data` for each joint; keys are grey lines and black dots.
    """
    curves = [tr.angle_curves() for tr in joint_trajectories(source, joint, methods, key_frames=key_frames)]
    return _plot_curves(curves, ax, 3.4, 3.0)


def plot_angular_speed(source: Source, joint, methods: Sequence[str] | str | None = None, *,
                       key_frames: npt.ArrayLike | None = None, ax=None) -> Figure:
    """Angular speed over the frames, per method, in degrees per second.

    Slerp is flat within each segment and jumps at keys, nlerp bulges in the middle of a
    segment, Euler lerp spikes where its angles swing, the spline is continuous at keys.

    Parameters
    ----------
    source, methods, key_frames
        As for :func:`~humocap.plots.trajectories.trajectories`.
    joint : str, int or sequence of them
        One panel per joint.
    ax : Axes or array of Axes, optional
        One axes per joint; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        Draws :func:`angular_speed_data` for each joint; keys are grey lines.
    """
    curves = [tr.speed_curves() for tr in joint_trajectories(source, joint, methods, key_frames=key_frames)]
    return _plot_curves(curves, ax, 7.0, 3.2)


# Display axes for 3D: matplotlib's z is up; humocap's y is.  (Z, X, Y) is a cyclic
# permutation of (X, Y, Z), so the picture stays right-handed (not mirrored).
_DISPLAY = [2, 0, 1]


def _view(points: np.ndarray) -> tuple[float, float]:
    """Elevation and azimuth (degrees) to look at paths on the unit sphere: at their middle
    for a small patch (face on), tilted towards the normal of their plane for long arcs
    (which would be seen edge on from their middle)."""
    centre = points.mean(axis=0)
    normal = np.linalg.svd(points, full_matrices=False)[2][-1]
    normal = normal if normal[2] >= 0 else -normal            # from above rather than below
    if np.linalg.norm(centre) < 1e-6:
        v = normal
    else:
        c = centre / np.linalg.norm(centre)
        spread = np.arccos(np.clip(points @ c, -1, 1)).max()  # radians from the middle
        v = c + min(spread, 1.0) * normal
    v = v / np.linalg.norm(v)
    return float(np.degrees(np.arcsin(np.clip(v[2], -1, 1)))), float(np.degrees(np.arctan2(v[1], v[0])))


def _draw_sphere(ax, path: SpherePath) -> None:
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 25), np.linspace(0, np.pi, 13))
    ax.plot_wireframe(np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v),
                      color="0.8", lw=0.4, alpha=0.6)
    for label, p in path.points.items():
        d = p[:, _DISPLAY]
        ax.plot(*d.T, lw=1.8, label=f"{label} ({path.length_deg(label):.1f}°)", **_style(label))
        ax.scatter(*d.T, s=5, color=_style(label).get("color", "k"), depthshade=False)
    k = path.keys[:, _DISPLAY]
    ax.scatter(*k.T, s=40, color="k", depthshade=False, label="keys", zorder=5)
    elev, azim = _view(np.concatenate(list(path.points.values()))[:, _DISPLAY])
    ax.view_init(elev=elev, azim=azim)
    for axis, name in enumerate(("x (left)", "y (up)", "z (forward)")):   # humocap's axes
        tip = np.eye(3)[axis][_DISPLAY] * 1.25
        ax.plot(*np.column_stack([np.zeros(3), tip]), color="0.4", lw=0.8)
        ax.text(*tip * 1.05, name, color="0.3", fontsize=9)
    ax.set(xlim=(-1, 1), ylim=(-1, 1), zlim=(-1, 1), title=f"{path.joint}: segment direction "
           "(parent frame), a dot per frame")
    ax.set_axis_off()
    ax.set_box_aspect((1, 1, 1))
    ax.legend(fontsize="small", loc="center left", bbox_to_anchor=(1.02, 0.5), title="path length")


def plot_sphere_path(source: Source, joint, methods: Sequence[str] | str | None = None, *,
                     key_frames: npt.ArrayLike | None = None, ax=None, fig: Figure | None = None) -> Figure:
    """The path of a joint's segment direction on the unit sphere, per method, in 3D.

    A dot per frame shows the speed (crowded dots: slow); the legend gives each path's
    length on the sphere.  Directions are in the parent's frame, the view looks at the
    middle of the paths.

    Parameters
    ----------
    source, methods, key_frames
        As for :func:`~humocap.plots.trajectories.trajectories`.
    joint : str, int or sequence of them
        One sphere per joint.
    ax : 3D Axes or array of them, optional
        One per joint (``fig.add_subplot(projection="3d")``).
    fig : Figure, optional
        Add the spheres to this figure (side by side) instead of a new one.

    Returns
    -------
    matplotlib.figure.Figure
        Draws :func:`sphere_path_data` for each joint.
    """
    paths = [tr.sphere_path() for tr in joint_trajectories(source, joint, methods, key_frames=key_frames)]
    fig, axes = _panels(ax, 1, len(paths), figsize=(7.5 * len(paths), 5.5), fig=fig, projection="3d")
    for path, a in zip(paths, axes[0]):
        _draw_sphere(a, path)
    return fig


def plot_quaternion_slice(q0: npt.ArrayLike, q1: npt.ArrayLike, t: npt.ArrayLike | None = None, *,
                          shortest_path: bool = True, full_circle: bool = False, ax=None) -> Figure:
    """The 4D picture of nlerp and slerp: the plane through ``q0``, ``q1`` and the origin.

    Unit quaternions lie on the unit circle of this plane.  nlerp walks the straight chord at
    equal steps and pushes each point out to the circle (dotted rays): its ticks on the circle
    crowd at the ends.  Slerp walks the arc at equal steps.  ``-q1`` is the same rotation as
    ``q1`` (the double cover); the shortest path goes to whichever is nearer ``q0``.

    Parameters
    ----------
    q0, q1, t, shortest_path
        As for :func:`quaternion_slice_data`.
    full_circle : bool
        Show the whole circle with ``-q0`` and the other sign of ``q1``; default the part
        between the origin and the arc.
    ax : Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
        Draws :func:`quaternion_slice_data`: slerp ticks outside the circle, nlerp inside.
    """
    s = quaternion_slice_data(q0, q1, t, shortest_path=shortest_path)
    fig, axes = _panels(ax, 1, 1, figsize=(6, 6))
    ax = axes[0, 0]
    nl, sl = _STYLE["nlerp"]["color"], _STYLE["slerp"]["color"]
    a = np.linspace(0, 2 * np.pi, 361)
    ax.plot(np.cos(a), np.sin(a), color="0.75", lw=1, label="unit quaternions")
    arc = np.linspace(0, s.omega, 100)
    ax.plot(np.cos(arc), np.sin(arc), color=sl, lw=2.5, label="slerp: the arc")
    end = np.array([np.cos(s.omega), np.sin(s.omega)])
    q1_name = "−q1" if s.flipped else "q1"
    ax.plot([1, end[0]], [0, end[1]], color=nl, lw=1, label=f"nlerp: the chord (1−t)·q0 + t·{q1_name}")
    ax.plot(*s.chord.T, "s", color=nl, ms=3.5, mfc="white")
    for p in s.nlerp:
        ax.plot([0, p[0]], [0, p[1]], ":", color=nl, lw=0.7)
    for pts, (r0, r1), label, color in ((s.slerp, (1.0, 1.07), "slerp, equal steps of t", sl),
                                        (s.nlerp, (0.93, 1.0), "nlerp, equal steps of t", nl)):
        ax.plot(np.stack([pts[:, 0] * r0, pts[:, 0] * r1]), np.stack([pts[:, 1] * r0, pts[:, 1] * r1]),
                color=color, lw=2)
        ax.plot([], [], color=color, lw=2, label=label)
    for ti, p in zip(s.t, s.slerp):
        if ti in (0, 0.25, 0.5, 0.75, 1):
            ax.annotate(f"t={ti:g}", p * 1.09, ha="left" if p[0] >= 0 else "right", fontsize=8, color=sl)
    named = [([1.0, 0.0], "q0", "k"), (end, q1_name, "k")]
    if full_circle:
        named += [(-end, "q1 (as given)" if s.flipped else "−q1 (same rotation)", "w"),
                  ([-1.0, 0.0], "−q0 (same rotation)", "w")]
    for p, name, face in named:                         # labels inside the circle
        p = np.asarray(p)
        ax.plot(*p, "o", mfc=face, mec="k", ms=7, zorder=5)
        ax.annotate(name, p, xytext=-12 * p, textcoords="offset points",
                    ha=_side(p[0], "left", "right"), va=_side(p[1], "bottom", "top"))
    ax.plot(0, 0, "k+")
    if full_circle:
        lim = {"xlim": (-1.3, 1.3), "ylim": (-1.3, 1.3)}
    else:
        corners = np.vstack([[0.0, 0.0], np.cos(arc)[:, None] * [1, 0] + np.sin(arc)[:, None] * [0, 1]])
        lo, hi = corners.min(axis=0) - 0.2, corners.max(axis=0) + 0.2
        lim = {"xlim": (lo[0], hi[0]), "ylim": (lo[1], hi[1])}
    ax.set(aspect="equal", xlabel="along q0", ylabel="in the plane, ⊥ q0", **lim,
           title=f"q0 and {q1_name} in their plane of R⁴:\nΩ = {np.degrees(s.omega):.1f}° apart, "
                 f"a {2 * np.degrees(s.omega):.1f}° rotation")
    ax.legend(fontsize="small", loc="upper left" if full_circle else "best")
    return fig


def _side(c: float, negative: str, positive: str) -> str:
    """Text alignment for a label placed towards the centre from a point at coordinate ``c``."""
    return positive if c > 0.3 else negative if c < -0.3 else "center"
