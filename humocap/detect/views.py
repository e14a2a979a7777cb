"""Proposals on several calibrated views: the detector in every view, one pose fitted to all.

One job: :func:`propose_views`, the rig editor's Propose: BlazePose's landmarks in each
view's image (:func:`humocap.detect.detect_pose`), mapped to the humanoid's joints and sites
(:func:`humocap.fit.landmarks.targets_from_mediapipe`), and one pose fitted to the targets
of every view (:func:`humocap.fit.fit_pose` with a list of views).  A view in which the
detector swapped the person's left and right is found by the fit (``flips="auto"``:
:attr:`~humocap.fit.views.MultiViewFit.swapped`), and its targets come back relabelled.

Conventions: each view's image and targets in that camera's own pixels (the video's full
size, lens included); cameras in humocap's world (+Y up, metres).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..camera import Camera
from ..errors import HumocapError
from ..fit import fit_pose
from ..fit.landmarks import targets_from_mediapipe
from ..fit.views import SWAP_GROUPS, MultiViewFit
from ..motion import Pose
from ..skeleton import Skeleton
from . import LANDMARK_NAMES, detect_pose

__all__ = ["propose_views", "exchanged"]


def exchanged(targets: Mapping[str, tuple[float, float]], group: str) -> dict[str, tuple[float, float]]:
    """``targets`` with the left/right labels of ``group`` exchanged (``"all"``, or one of
    :data:`humocap.fit.views.SWAP_GROUPS`): ``l_knee``'s pixel becomes ``r_knee``'s and back."""
    if group != "all" and group not in SWAP_GROUPS:
        raise HumocapError(f"group: expected 'all' or one of {', '.join(SWAP_GROUPS)}, got {group!r}")
    out = {}
    for name, uv in targets.items():
        side = name[:2]
        swap = side in ("l_", "r_") and (group == "all" or any(part in name for part in SWAP_GROUPS[group]))
        out[("r_" if side == "l_" else "l_") + name[2:] if swap else name] = uv
    return out


def propose_views(skeleton: Skeleton, cameras: Mapping[str, Camera], images: Mapping[str, np.ndarray], *,
                  init: Pose | None = None, min_visibility: float = 0.5,
                  models: str | None = None) -> tuple[MultiViewFit, dict[str, dict[str, tuple[float, float]]]]:
    """A pose proposed from every view's image.

    Parameters
    ----------
    skeleton : Skeleton
    cameras : dict of str to Camera
        The views (name → calibrated camera at its image's size).
    images : dict of str to ndarray
        Each view's RGB ``uint8`` image ``(H, W, 3)``, of its camera's size.
    init : Pose, optional
        The fit's start (e.g. the key's pose); default the rest pose placed from the views.
    min_visibility : float
        Landmarks the detector sees less well are left out.
    models : str, optional
        The folder of the detector's models (default :func:`humocap.detect.models_dir`).

    Returns
    -------
    (MultiViewFit, dict)
        The fit, and view → its targets (point → ``(u, v)``), relabelled where the fit found
        the detector's left and right swapped; views where no person was found are left out.

    Raises
    ------
    HumocapError
        Naming the view: an image missing or of another size than its camera; or "no
        person found" in every view.
    """
    targets: dict[str, dict[str, tuple[float, float]]] = {}
    for name, cam in cameras.items():
        if name not in images:
            raise HumocapError(f"images: no image for view {name!r}")
        image = np.asarray(images[name])
        if image.shape[:2] != (cam.height, cam.width):
            raise HumocapError(f"images[{name!r}]: expected {cam.width}×{cam.height} pixels (its camera's), got "
                               f"{image.shape[1]}×{image.shape[0]}")
        found = detect_pose(image, models=models)
        if found is None:
            continue
        rows = np.column_stack([found.landmarks, np.zeros(len(found.landmarks)), found.visibility])
        seen = targets_from_mediapipe(LANDMARK_NAMES, rows, min_visibility=min_visibility, camera=cam)
        if seen:
            targets[name] = seen
    if not targets:
        raise HumocapError(f"no person found in any of the views {', '.join(cameras)}")
    result = fit_pose(skeleton, {n: (cameras[n], t) for n, t in targets.items()}, None, init=init, flips="auto")
    for name, group in getattr(result, "swapped", {}).items():
        targets[name] = exchanged(targets[name], group)
    return result, targets
