"""The notebook's user interface (ipywidgets, anywidget): the posing editor and its pickers.

:class:`PoseEditor` (:mod:`humocap.widgets.editor`) poses the humanoid over a video; its
frame is a :class:`FrameCanvas` (:mod:`humocap.widgets.canvas`), whose handles are dragged
in the browser.  :class:`RigEditor` (:mod:`humocap.widgets.rig_editor`) poses it on 2–4
calibrated views of a rig at once.  This package is the only part of humocap that imports ipywidgets
(``pip install 'humocap[notebook]'``); nothing in humocap imports it, and everything it
shows is made by the modules below it (:mod:`humocap.session`, :mod:`humocap.overlay`,
:mod:`humocap.render`, :mod:`humocap.view3d`), which work without it.
"""

from __future__ import annotations

from .canvas import FrameCanvas
from .editor import JOINT_GROUPS, PoseEditor
from .picker import key_picker
from .rig_editor import RigEditor

__all__ = ["FrameCanvas", "JOINT_GROUPS", "PoseEditor", "RigEditor", "key_picker"]
