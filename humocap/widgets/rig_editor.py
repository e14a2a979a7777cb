"""The editor on several synchronised cameras: one humanoid, handles in every view.

One job: :class:`RigEditor`, 2–4 views of a :class:`humocap.rig.Rig` side by side, each a
:class:`~humocap.widgets.canvas.FrameCanvas` with the model projected through that view's
calibrated camera (lens included) as a stick figure and a handle on every joint and site.
A handle dragged in any view sets that point's target *in that view*; the one pose is
fitted to the targets of every view at once (:class:`humocap.rig_session.RigSession`), so
the model moves in all of them.  Each view shows its residuals (px per target, and its
RMS in the view's title).  With two views or more there is no depth to choose: a flip asks
nothing of the fit, and the status line says so.  Keys, undo/redo, autosave and a second
editor's detection are the session's; the key file is format version 3 (the rig's cameras
and every view's targets, :mod:`humocap.io.rigkeys`).

Pixels: each canvas shows a display copy of its view; drags arrive in the display's pixels
and go to the session in the video's (:func:`humocap.targets.scale_pixels`).
"""

from __future__ import annotations

import os
from pathlib import Path

import ipywidgets as W
import numpy as np

from ..body_terms import COLOR_LEGEND
from ..errors import HumocapError
from ..io.rigkeys import KeyRig, RigKeyframeSet
from ..overlay import draw_skeleton, encode_jpeg, figure_colors
from ..rig import Rig
from ..rig_session import RigSession
from ..skeleton import Skeleton, forward_kinematics
from ..targets import scale_pixels
from ..video.image import resize
from . import owners
from .canvas import FrameCanvas

__all__ = ["RigEditor", "MAX_VIEWS"]

#: The most views shown side by side.
MAX_VIEWS = 4

#: Each view's canvas without what one view alone needs: the top view (every view sees the
#: depth) and the colour legend (shown once, under the views).
_STYLE = "<style>.hc-rig .hc-depth, .hc-rig .hc-legend { display: none; }</style>"


def _display_size(size: tuple[int, int], width: int) -> tuple[int, int]:
    w, h = size
    return int(width), max(1, int(round(h * width / w)))


class RigEditor:
    """Pose one humanoid on 2–4 views of a rig.

    Parameters
    ----------
    rig : humocap.rig.Rig
        The cameras and their synchronised videos.
    path : str or os.PathLike
        The key file (format version 3): opened when it exists (its rig must have the same
        views), else created on the first edit.
    skeleton : Skeleton, optional
        For a new key file (default: ``Skeleton.humanoid()``).
    views : sequence of str, optional
        The views shown, in order (default: the rig's first four); the first is the key
        file's reference view.
    cameras : dict of str to Camera, optional
        The cameras the model is posed through, in humocap's world (+Y up, metres): by
        default the rig's; e.g. ``humocap.calibration.y_up(rig.cameras)`` for a calibration
        whose world is +Z up (Qualisys).  For a new key file only (an existing one keeps
        its own).
    view_width : int
        Display width of each view, CSS pixels.
    autosave : bool
    """

    def __init__(self, rig: Rig, path: str | os.PathLike, *, skeleton: Skeleton | None = None,
                 views=None, cameras=None, view_width: int = 320, autosave: bool = True):
        if not isinstance(rig, Rig):
            raise HumocapError(f"rig: expected a humocap.rig.Rig, got {type(rig).__name__}")
        names = list(rig.names)[:MAX_VIEWS] if views is None else list(views)
        unknown = [n for n in names if n not in rig.cameras]
        if unknown:
            raise HumocapError(f"views: {unknown[0]!r} is not a camera of the rig ({', '.join(rig.names)})")
        if not 1 <= len(names) <= MAX_VIEWS:
            raise HumocapError(f"views: expected 1 to {MAX_VIEWS} views, got {len(names)}")
        self.rig = rig
        self.path = Path(path)
        self._closed = False
        owners.take_over(self.path, self)     # an editor of this kernel on the same file closes
        cams = dict(rig.cameras if cameras is None else cameras)
        missing = [n for n in names if n not in cams]
        if missing:
            raise HumocapError(f"cameras: no camera {missing[0]!r} (the views are {', '.join(names)})")
        self.session = self._open_session(names, skeleton, autosave, cams)
        self.views = tuple(names)
        self._full = {n: self.session.view_camera(n) for n in names}
        self._sizes = {n: _display_size(self._full[n].size, view_width) for n in names}
        self._display_cams = {n: self._full[n].scaled(*self._sizes[n]) for n in names}
        self._frames: dict[tuple[str, int], np.ndarray] = {}
        self.canvases = {n: FrameCanvas(*self._sizes[n]) for n in names}
        self.titles = {n: W.HTML() for n in names}
        sk = self.session.skeleton
        self._colors = figure_colors(sk)
        for n, canvas in self.canvases.items():
            canvas.on_drag(lambda point, u, v, final, n=n: self._on_drag(n, point, u, v, final))
            canvas.on_action(lambda action, point, n=n: self._on_action(n, action, point))
            canvas.on_key(self._on_key)
        self.frame_slider = W.IntSlider(value=0, min=0, max=max(len(rig) - 1, 0), description="frame",
                                        continuous_update=False, layout=W.Layout(width="100%"))
        self.frame_slider.observe(lambda ch: self.go_to(ch["new"]), names="value")
        self.undo_button = W.Button(description="Undo", icon="undo")
        self.redo_button = W.Button(description="Redo", icon="repeat")
        self.undo_button.on_click(lambda _b: self._run(self.session.undo))
        self.redo_button.on_click(lambda _b: self._run(self.session.redo))
        self.propose_button = W.Button(description="Propose", icon="magic",
                                       tooltip="the detector (BlazePose) in every view, then one pose fitted to all")
        self.propose_button.on_click(lambda _b: self.propose())
        self.status = W.HTML()
        columns = [W.VBox([self.titles[n], self.canvases[n]], layout=W.Layout(width=f"{self._sizes[n][0] + 12}px"))
                   for n in names]
        views_box = W.HBox(columns, layout=W.Layout(flex_flow="row wrap"))
        views_box.add_class("hc-rig")
        legend = " ".join(f'<span style="color:{e.hex}">●</span> {e.text}' for e in COLOR_LEGEND)
        buttons = W.HBox([self.propose_button, self.undo_button, self.redo_button, W.HTML(legend)])
        self.widget = W.VBox([W.HTML(_STYLE), views_box, self.frame_slider, buttons, self.status])
        self.last_error: str = ""
        self.refresh()

    # ------------------------------------------------------------------ set-up
    def _open_session(self, names: list[str], skeleton: Skeleton | None, autosave: bool, cams: dict) -> RigSession:
        if self.path.exists():
            session = RigSession.open(self.path, autosave=autosave)
            have = list(session.view_names)
            if have[:len(names)] != names and sorted(have) != sorted(names):
                session.close()
                raise HumocapError(f"{self.path}: the key file's rig has the views {', '.join(have)}, not "
                                   f"{', '.join(names)}")
            return session
        sk = skeleton if skeleton is not None else Skeleton.humanoid()
        whole = self.rig.key_rig()             # the views shown, through the cameras given
        key_rig = KeyRig.of({n: cams[n] for n in names}, {n: whole.view(n).video for n in names},
                            {n: whole.view(n).offset for n in names}, whole.calibration)
        keys = RigKeyframeSet(sk, self.rig.fps, len(self.rig), rig=key_rig)
        return RigSession(keys, self.path, autosave=autosave)

    def _ipython_display_(self) -> None:
        from IPython.display import display

        display(self.widget)

    # ------------------------------------------------------------------ drawing
    def _frame(self, view: str, i: int) -> np.ndarray:
        key = (view, i)
        img = self._frames.get(key)
        if img is None:
            if len(self._frames) > 8 * len(self.views):
                self._frames.clear()
            img = self._frames[key] = resize(self.rig.frame(view, i), self._sizes[view])
        return img

    def _points(self, view: str) -> tuple[np.ndarray, np.ndarray]:
        """(joints (J, 2), all points (P, 2)) of the current pose in ``view``'s display pixels."""
        sk = self.session.skeleton
        pose = self.session.pose
        _, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
        uv = self._display_cams[view].project(sk.point_positions(tf))
        return uv[:len(sk)], uv

    def refresh(self, views=None) -> None:
        """Redraw ``views`` (default all): frame, stick figure, handles, targets, residuals."""
        s = self.session
        sk = s.skeleton
        residuals = s.residuals_by_view()
        rms = {n: float(np.sqrt(np.nanmean(r ** 2))) if np.isfinite(r).any() else float("nan")
               for n, r in residuals.items()}
        for n in self.views if views is None else views:
            joints, uv = self._points(n)
            img = draw_skeleton(self._frame(n, s.frame), joints, sk.parents, color=self._colors)
            full = self._full[n].size
            targets = {p: tuple(scale_pixels(t.uv, full, self._sizes[n])) for p, t in s.view_targets(n).items()}
            pinned = [p for p, t in s.view_targets(n).items() if t.pinned]
            res = {p: float(residuals[n][i]) for i, p in enumerate(sk.point_names) if np.isfinite(residuals[n][i])}
            canvas = self.canvases[n]
            canvas.value = encode_jpeg(img, 85)
            canvas.show_points(sk.point_names, uv, sites=sk.site_names, targets=targets, pinned=pinned,
                               residuals=res, seq=canvas.drag_seq)
            shown = f"{rms[n]:.1f} px RMS over {len(pinned)} targets" if np.isfinite(rms[n]) else "no targets"
            self.titles[n].value = f"<b>{n}</b> · {shown}"
        key = "key" if s.is_key else "in-between"
        note = f" · {self.last_error}" if self.last_error else ""
        depth = " · depth seen by every view (no flip to choose)" if len(self.views) > 1 else ""
        self.status.value = f"frame {s.frame} ({key}) · {len(s.keys)} keys{depth}{note}"
        self.undo_button.disabled = not s.can_undo
        self.redo_button.disabled = not s.can_redo

    # ------------------------------------------------------------------ input
    def _run(self, action, *args) -> None:
        try:
            action(*args)
            self.last_error = ""
        except HumocapError as exc:
            self.last_error = str(exc)
        self.refresh()

    def _on_drag(self, view: str, point: str, u: float, v: float, final: bool) -> None:
        full = self._full[view].size
        uv = scale_pixels([u, v], self._sizes[view], full)
        try:
            self.session.drag_in(view, point, uv, final=final)
            self.last_error = ""
        except HumocapError as exc:
            self.last_error = str(exc)
        self.refresh()

    def _on_action(self, view: str, action: str, point: str) -> None:
        s = self.session
        if action == "clear_target" and point:
            self._run(s.clear_view_target, view, point)
        elif action == "clear_targets":
            self._run(lambda: [s.clear_view_target(view, p) for p in list(s.view_targets(view))])
        elif action == "flip":
            self.last_error = "no flip with several views: every view sees the depth" if len(self.views) > 1 else \
                "flip: use the one-camera editor (PoseEditor) for a single view's depth branches"
            self.refresh()
        elif action in ("pin", "unpin"):
            self.last_error = "every target set in a view is pinned; clear it to let the fit move that point"
            self.refresh()

    def _on_key(self, command: str) -> None:
        s = self.session
        if command == "next_frame":
            self.go_to(min(s.frame + 1, len(self.rig) - 1))
        elif command == "previous_frame":
            self.go_to(max(s.frame - 1, 0))
        elif command in ("next_key", "previous_key"):
            f = s.next_key() if command == "next_key" else s.previous_key()
            if f is not None:
                self.go_to(f)
        elif command == "undo":
            self._run(s.undo)
        elif command == "redo":
            self._run(s.redo)
        elif command == "set_key":
            self._run(s.set_key)

    def propose(self) -> None:
        """Run the detector in every view on this frame and fit the one pose to all of its
        landmarks (a view whose left and right the detector swapped is relabelled by the fit,
        ``flips="auto"``); the landmarks become each view's targets.  One undo step.  Needs
        the ``detect`` extra and its models (``humocap models install``)."""
        try:
            from ..detect.views import propose_views
        except ImportError as exc:
            self.last_error = f"Propose needs the detect extra: pip install 'humocap[detect]' ({exc})"
            self.refresh()
            return
        self.status.value = "proposing: the detector in every view…"
        s = self.session
        try:
            images = {n: self.rig.frame(n, s.frame) for n in self.views}
            result, targets = propose_views(s.skeleton, {n: s.view_camera(n) for n in self.views}, images,
                                            init=s.pose if s.is_key else None)
            s.apply_views(result.pose, targets)
            self.last_error = ""
        except HumocapError as exc:
            self.last_error = str(exc)
        self.refresh()

    def go_to(self, frame: int) -> None:
        """Show the rig's ``frame`` in every view."""
        self._run(self.session.go_to, int(frame))
        if self.frame_slider.value != self.session.frame:
            self.frame_slider.value = self.session.frame

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self, *, notice: str = "closed: run the cell again to edit") -> None:
        """Flush the key file, close the session; the views grey out and say so."""
        if self._closed:
            return
        self._closed = True
        try:
            for canvas in self.canvases.values():
                canvas.close_view(notice)
            for button in (self.undo_button, self.redo_button, self.frame_slider):
                button.disabled = True
            self.status.value = notice
            self.session.close()
        finally:
            owners.release(self.path, self)
