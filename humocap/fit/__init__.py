"""Assisted posing: fit the humanoid to 2D targets (joints and sites a user drags).

One job: the math of issue 10's solver, in numpy and scipy only (no video, render or
widget code).  The pieces:

* :func:`fit_pose` / :class:`PoseFit` (:mod:`humocap.fit.solve`): robust, bounded
  Levenberg–Marquardt over root translation, root rotation and joint rotations;
  :class:`DragFit`, the same fit kept between the pointer moves of one drag.
* ``fit_pose(skeleton, {name: (camera, targets), ...})`` (:mod:`humocap.fit.views`): one
  pose on several calibrated cameras, lens distortion included (:class:`MultiViewFit`,
  per-view residuals; :class:`MultiViewDragFit` for a drag in any view).
* :func:`depth_alternatives`, :func:`flip`, :func:`branch` (:mod:`humocap.fit.depth`):
  the mirror solutions of limbs that project to the same pixels, ranked.
* :data:`ANATOMICAL_LIMITS_DEG`, :func:`anatomical_limits` (:mod:`humocap.fit.limits`):
  ranges of motion with their sources.
* :mod:`humocap.fit.landmarks`: MediaPipe Pose and COCO keypoints as targets.

Conventions: pixels as :mod:`humocap.camera`; skeleton and poses as
:mod:`humocap.skeleton` and :mod:`humocap.motion`.
"""

from .depth import DepthAlternative, branch, depth_alternatives, flip, inbetween
from .limits import ANATOMICAL_LIMITS_DEG, LIMIT_SOURCES, anatomical_limits
from .solve import DragFit, PoseFit
from .views import MultiViewDragFit, MultiViewFit, NoDepthChoice, View, fit_pose

__all__ = ["fit_pose", "PoseFit", "DragFit", "MultiViewFit", "MultiViewDragFit", "View", "NoDepthChoice",
           "depth_alternatives", "DepthAlternative", "flip", "branch",
           "inbetween", "ANATOMICAL_LIMITS_DEG", "LIMIT_SOURCES", "anatomical_limits"]
