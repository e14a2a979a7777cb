"""What the editor makes from the session: a video of the motion over the clip, a 3D view
(a mixin of :class:`~humocap.widgets.PoseEditor`).

One job: :meth:`export_video` (:func:`humocap.overlay.export_overlay` with the editor's
video, motion, camera and render thread) and :meth:`view_3d` (:mod:`humocap.view3d`).
"""

from __future__ import annotations

import os
from pathlib import Path

import ipywidgets as W
import numpy as np

from ..overlay import export_overlay
from ..skeleton import forward_kinematics

__all__ = ["EditorOutput"]


class EditorOutput:
    """Mixed into :class:`~humocap.widgets.PoseEditor`."""

    def export_video(self, path: str | os.PathLike, *, view: str = "mesh", method: str | None = None,
                     opacity: float | None = None, full_size: bool = True, progress: bool = True,
                     codec: str | None = None) -> Path:
        """Write the interpolated motion over the video as a new video (mp4 or avi):
        :func:`humocap.overlay.export_overlay` of the editor's video, motion and camera.

        Parameters
        ----------
        view : {"mesh", "skeleton"}
            The shaded model or the fast stick figure.
        method : str, optional
            Interpolation between keys (default: the editor's).
        opacity : float, optional
            Of the mesh (default: the editor's "model opacity").
        full_size : bool
            At the video's own size (default) or at the editor's display size.
        progress : bool
            Show a progress bar in the notebook (once the export has started).
        codec : {"mpeg4", "h264", "mjpeg"}, optional
            See :func:`humocap.video.write_video`; ``"h264"`` plays in the browser (even
            frame sizes only).
        """
        camera = self.camera if full_size else self.display_camera
        bar = None

        def report(done: int, total: int) -> None:
            nonlocal bar
            if bar is None:                   # on the first report: after every check
                bar = self._progress_bar(total, f"export {Path(path).name}")
            bar.value = done

        motion = self.session.motion(method)
        if len(motion) != len(self.video):    # keys past a shorter video's end: one pose a frame
            motion = self.keys.interpolate(method or self.session.method, frames=np.arange(len(self.video)))
        def export(scene=None):
            if scene is not None:             # on the render thread: of the current skeleton
                scene = self._scene(scene, camera)
            return export_overlay(self.video, motion, camera, path, view=view,
                                  opacity=self.opacity.value if opacity is None else opacity, codec=codec,
                                  progress=report if progress else None, scene=scene)
        # the mesh view draws with the editor's own scene, on its render thread (no second scene
        # to build); the stick figure needs none
        out = self._worker.run(export) if view == "mesh" else export()
        if bar is not None:
            bar.bar_style = "success"
        return out

    @staticmethod
    def _progress_bar(total: int, label: str):
        bar = W.IntProgress(value=0, min=0, max=total, description=label,
                            style={"description_width": "initial"})
        try:
            from IPython import get_ipython
            from IPython.display import display
            if get_ipython() is not None:
                display(bar)
        except ImportError:  # pragma: no cover - IPython comes with ipywidgets
            pass
        return bar

    def view_3d(self):
        """A 3D view of the current pose (PyVista, trame backend) to orbit and check depth.

        It follows the editor: every pose shown on the frame (a slider, a drag, a flip, another
        frame) is shown there too, until it is closed or another 3D view is made."""
        from ..view3d import interactive_view  # trame, anywidget: loaded on first use
        pose = self.session.pose
        _, tf = forward_kinematics(self.skeleton, pose.root_position, pose.rotations)
        view = interactive_view(self.skeleton, tf, camera=self.camera)
        self._view3d = view
        return view

    def _follow_in_3d(self, pose) -> None:
        """On the render thread: show ``pose`` in the open 3D view (coalesced, no wait)."""
        view = getattr(self, "_view3d", None)
        if view is None:
            return
        _, tf = forward_kinematics(self.skeleton, pose.root_position, pose.rotations)
        try:
            view.update(tf, wait=False)
        except RuntimeError:                  # the user closed it
            self._view3d = None
