"""The built-in demo: a procedural walk, rendered over a procedural scene, as a video.

So that humocap works from a fresh clone with no data, :func:`demo_video` makes a short
clip of the built-in humanoid walking across the view, and :func:`demo_truth` gives the
exact motion and per-frame cameras it was rendered with, to compare posed key frames
against.

* :func:`walk_motion` — a slow walk: hip, knee and ankle follow normal-gait curves
  (periodic splines through textbook angles), arms, pelvis and trunk swing as
  sinusoids.  The humanoid faces and walks along world +X (sideways across the default
  camera's view); the root moves so that the standing foot does not slide, and its
  height is chosen every frame so that the lowest point of the body touches the floor
  ``y = 0`` (which gives the vertical bob).
* :func:`demo_video` — 640×360, 25 fps, 120 frames (4.8 s), mp4 (MPEG-4 Part 2): a sky, distant
  hills, a paved path on grass, a house, trees and fence posts (texture for optical
  flow), the walker's soft shadow, and a hand-held camera shake (a small, smooth
  rotation about the camera centre, so the background moves exactly as the camera
  does).  Cached in ``$XDG_CACHE_HOME/humocap`` (default ``~/.cache/humocap``).

Conventions as everywhere in humocap: metres, seconds, radians, world +Y up, frames
0-based with ``time = frame / fps``, cameras with OpenCV axes (:mod:`humocap.camera`).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .camera import Camera
from .errors import HumocapError
from .io.files import atomic_write_text
from .motion import Motion
from .rotations import matrix_from_quat, quat_from_euler, quat_from_rotvec
from .skeleton import Skeleton, forward_kinematics

__all__ = [
    "DEMO_FPS",
    "DEMO_FRAMES",
    "DEMO_SIZE",
    "DemoTruth",
    "demo_truth",
    "demo_video",
    "walk_motion",
]

DEMO_SIZE = (640, 360)           #: (width, height) of the demo clip, pixels
DEMO_FPS = 25                    #: its frame rate
DEMO_FRAMES = 120                #: its length in frames (4.8 s)
_CONTENT_VERSION = 2             # bump whenever the clip's pixels would change
_CACHE_NAME = "demo-walk-v1.mp4"
_SEED = 20240917

_CYCLE_S = 1.6                   # one gait cycle (two steps), seconds: a slow walk


# ----------------------------------------------------------------------------- motion
# Sagittal joint angles over one gait cycle (fraction of the cycle from heel strike,
# degrees), after the normal-walking curves in D. A. Winter, "Biomechanics and Motor
# Control of Human Movement" (4th ed., Wiley 2009), ch. 1 and 7, rounded and a little
# smaller for a slow walk.  Flexion positive; the ankle is dorsiflexion positive.
# Stance lasts from heel strike (0) to toe-off (0.62).
_GAIT = {
    "hip": ((0, 18), (0.1, 15), (0.3, 3), (0.5, -7), (0.6, -4), (0.75, 12), (0.87, 19)),
    "knee": ((0, 3), (0.15, 15), (0.4, 4), (0.6, 35), (0.72, 58), (0.85, 33), (0.97, 3)),
    "ankle": ((0, 0), (0.08, -5), (0.45, 8), (0.62, -12), (0.75, 0)),
}
_TOE_OFF = 0.62


def _gait_curve(name: str, cycle: np.ndarray) -> np.ndarray:
    """Radians at cycle fractions ``cycle`` (any real numbers; the curve is periodic)."""
    from scipy.interpolate import CubicSpline

    c, deg = np.array(_GAIT[name], float).T
    spline = CubicSpline(np.append(c, 1.0), np.append(deg, deg[0]), bc_type="periodic")
    return np.radians(spline(np.mod(cycle, 1.0)))


def _capsule_lows(skeleton: Skeleton, positions: np.ndarray, transforms: np.ndarray,
                  joints: np.ndarray) -> np.ndarray:
    """Height (F, S) of the lowest point of each joint's capsule (core shortened by its radius)."""
    start, end, r = skeleton.segment_starts[joints], skeleton.segment_ends[joints], skeleton.segment_radii[joints]
    length = np.linalg.norm(end - start, axis=1)
    w = (end - start) / np.where(length > 0, length, 1.0)[:, None]
    shrink = np.minimum(r, length / 2)[:, None]
    ends = [positions[:, joints, 1] + np.einsum("fsb,sb->fs", transforms[:, joints, 1, :3], core) - r
            for core in (start + w * shrink, end - w * shrink)]
    return np.minimum(*ends)


def walk_motion(skeleton: Skeleton | None = None, n_frames: int = DEMO_FRAMES,
                fps: float = DEMO_FPS) -> Motion:
    """A procedural walk along +X, centred on the origin, feet on the floor.

    Parameters
    ----------
    skeleton : Skeleton, optional
        Any skeleton with the built-in humanoid's joint names; default
        ``Skeleton.humanoid()`` (1.75 m).
    n_frames : int
        Number of frames.
    fps : float
        Frame rate.  The gait cycle (two steps) lasts 1.5 s whatever the frame rate.

    Returns
    -------
    Motion
        Root position and local rotations for every frame.  The body faces +X (the root
        turned 90° about +Y) and walks along the x axis at ``z = 0``, centred on
        ``x = 0`` (about 0.55 m/s: 2.6 m in the 4.8 s of the defaults).  The root moves
        so that the foot in stance (the lower one) does not slide, and its height is set
        every frame so that the lowest point of the body is on the floor ``y = 0``
        (which gives the vertical bob).
    """
    skeleton = Skeleton.humanoid() if skeleton is None else skeleton
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a Skeleton, got {type(skeleton).__name__}")
    if int(n_frames) != n_frames or n_frames < 1:
        raise HumocapError(f"n_frames: expected a whole number >= 1, got {n_frames!r}")
    if not (isinstance(fps, (int, float)) and 0 < fps < math.inf):
        raise HumocapError(f"fps: expected a frame rate > 0, got {fps!r}")
    n_frames = int(n_frames)
    cycle = np.arange(n_frames) / fps / _CYCLE_S            # gait cycles of the left leg
    euler = np.zeros((n_frames, len(skeleton), 3))           # intrinsic XYZ angles per joint

    def put(name: str, axis: int, value: np.ndarray | float) -> None:
        euler[:, skeleton.index(name), axis] = value

    put("HumanoidRoot", 1, np.pi / 2)                         # face +X
    legs = np.stack([cycle, cycle + 0.5], axis=1)              # the right leg half a cycle later
    for k, side in enumerate("lr"):
        c = legs[:, k]
        put(f"{side}_hip", 0, -_gait_curve("hip", c))          # thigh forward: -X
        put(f"{side}_knee", 0, _gait_curve("knee", c))         # shank back: +X
        put(f"{side}_ankle", 0, -_gait_curve("ankle", c))      # toes up: -X
        swing = np.cos(2 * np.pi * (c - 0.37))                 # arm forward with the other leg
        put(f"{side}_shoulder", 0, -np.radians(5 + 12 * swing))
        put(f"{side}_shoulder", 2, np.radians(6 if side == "l" else -6))   # off the hips
        put(f"{side}_elbow", 0, -np.radians(20 + 5 * (1 + swing)))
    turn = np.cos(2 * np.pi * cycle)                           # 1 at left heel strike
    put("sacroiliac", 1, -np.radians(4) * turn)               # left hip forward
    put("vl5", 0, np.radians(4))                               # slight forward lean
    put("vl5", 1, np.radians(3) * turn)                       # trunk counter-rotation
    put("skullbase", 0, -np.radians(3))
    put("skullbase", 1, -np.radians(2) * turn)
    rotations = quat_from_euler(euler, "XYZ")
    root = np.zeros((n_frames, 3))
    root[:, 1] = skeleton.offsets[0, 1]
    pos, tf = forward_kinematics(skeleton, root, rotations)   # walking on the spot
    # move the root so that the feet in stance stay put (blended during double support)
    ankle_x = pos[:, [skeleton.index("l_ankle"), skeleton.index("r_ankle")], 0]
    into_stance = np.mod(legs[:-1], 1.0) / _TOE_OFF              # 0..1 while on the floor
    weight = np.where(into_stance < 1, np.sin(np.pi * np.minimum(into_stance, 1)), 0.0)   # never both 0
    step = -np.sum(weight * np.diff(ankle_x, axis=0), axis=1) / np.sum(weight, axis=1)
    root[:, 0] = np.concatenate([[0.0], np.cumsum(step)])
    root[:, 0] -= (root[0, 0] + root[-1, 0]) / 2
    drawn = np.flatnonzero(skeleton.segment_radii > 0)
    root[:, 1] -= _capsule_lows(skeleton, pos, tf, drawn).min(axis=1)   # touch the floor
    return Motion(root, rotations, fps, skeleton)


# ----------------------------------------------------------------------------- truth
@dataclass(frozen=True, eq=False)
class DemoTruth:
    """What the demo clip shows, exactly.

    Attributes
    ----------
    motion : Motion
        The walk (:func:`walk_motion` with the demo's defaults).
    camera : Camera
        The nominal camera (``Camera.default(640, 360)``), the one to pose with.
    cameras : tuple of Camera
        The camera of every frame: the nominal one turned by the hand-held shake
        (a smooth rotation of under half a degree about its centre).
    """

    motion: Motion
    camera: Camera
    cameras: tuple[Camera, ...]


def _shake(n_frames: int, rng: np.random.Generator) -> np.ndarray:
    """Rotation vectors (F, 3), radians: slow sway plus a faster tremble, smooth."""
    t = np.arange(n_frames) / DEMO_FPS
    out = np.zeros((n_frames, 3))
    for freq, amp in ((0.35, 0.0035), (1.1, 0.0015), (3.3, 0.0005)):
        phase = rng.uniform(0, 2 * np.pi, 3)
        out += amp * np.sin(2 * np.pi * freq * t[:, None] + phase) * np.array([1.0, 1.0, 0.5])
    return out


def demo_truth() -> DemoTruth:
    """The ground truth of :func:`demo_video`: the walk and each frame's camera."""
    motion = walk_motion(Skeleton.humanoid(), DEMO_FRAMES, DEMO_FPS)
    camera = Camera.default(*DEMO_SIZE)
    turns = matrix_from_quat(quat_from_rotvec(_shake(DEMO_FRAMES, np.random.default_rng(_SEED))))
    # turning about the camera centre: x_cam' = D (R x + t)
    cameras = tuple(camera.with_pose(d @ camera.rotation, d @ camera.translation) for d in turns)
    return DemoTruth(motion, camera, cameras)


# ----------------------------------------------------------------------------- scenery
# The background is ray cast once, in numpy: sky, hills, a paved path on grass, and simple
# analytic shapes (boxes, spheres, upright cylinders) for a house, trees, a fence and crates.
_SUN = np.array([0.45, 0.8, 0.4]) / np.linalg.norm([0.45, 0.8, 0.4])
_SKY_LOW, _SKY_HIGH = np.array([200.0, 222, 240]), np.array([70.0, 130, 205])
_HAZE = np.array([172.0, 186, 176])
_PATH_HALF_WIDTH = 0.9


def _noise(x: np.ndarray, z: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Smooth value noise in [0, 1] at world coordinates (cells of 1 unit, periodic grid)."""
    n = grid.shape[0]
    x0, z0 = np.floor(x), np.floor(z)
    fx, fz = x - x0, z - z0
    fx, fz = fx * fx * (3 - 2 * fx), fz * fz * (3 - 2 * fz)     # smoothstep
    i, k = x0.astype(np.int64) % n, z0.astype(np.int64) % n
    i1, k1 = (i + 1) % n, (k + 1) % n
    top = grid[k, i] * (1 - fx) + grid[k, i1] * fx
    bottom = grid[k1, i] * (1 - fx) + grid[k1, i1] * fx
    return top * (1 - fz) + bottom * fz


def _hit_box(eye, d, lo, hi):
    """Distance along unit rays ``d`` (N, 3) to an axis-aligned box (inf: missed), normals."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (np.asarray(lo) - eye) / d, (np.asarray(hi) - eye) / d
    near = np.nan_to_num(np.minimum(t0, t1), nan=-np.inf)
    far = np.nan_to_num(np.maximum(t0, t1), nan=np.inf)
    t_in, axis = near.max(axis=1), near.argmax(axis=1)
    rows = np.arange(len(d))
    normal = np.zeros_like(d)
    normal[rows, axis] = -np.sign(d[rows, axis])
    return np.where((t_in <= far.min(axis=1)) & (t_in > 0), t_in, np.inf), normal


def _hit_sphere(eye, d, centre, radius):
    oc = eye - np.asarray(centre)
    b = d @ oc
    disc = b * b - (oc @ oc - radius * radius)
    t = -b - np.sqrt(np.maximum(disc, 0))
    t = np.where((disc > 0) & (t > 0), t, np.inf)
    normal = (eye + np.where(np.isfinite(t), t, 0)[:, None] * d - centre) / radius
    return t, normal


def _hit_trunk(eye, d, x, z, radius, height):
    """An upright cylinder standing on the floor at (x, z)."""
    ox, oz = eye[0] - x, eye[2] - z
    a = np.maximum(d[:, 0] ** 2 + d[:, 2] ** 2, 1e-12)
    b = d[:, 0] * ox + d[:, 2] * oz
    disc = b * b - a * (ox * ox + oz * oz - radius * radius)
    t = (-b - np.sqrt(np.maximum(disc, 0))) / a
    y = eye[1] + t * d[:, 1]
    t = np.where((disc > 0) & (t > 0) & (y >= 0) & (y <= height), t, np.inf)
    hit = eye + np.where(np.isfinite(t), t, 0)[:, None] * d
    normal = np.stack([hit[:, 0] - x, np.zeros(len(d)), hit[:, 2] - z], axis=1) / radius
    return t, normal


def _box(lo, hi, rgb):
    return _hit_box, (np.array(lo, float), np.array(hi, float)), (lo, hi), rgb


def _sphere(centre, radius, rgb):
    c = np.array(centre, float)
    return _hit_sphere, (c, radius), (c - radius, c + radius), rgb


def _trunk(x, z, radius, height, rgb):
    return _hit_trunk, (x, z, radius, height), ((x - radius, 0, z - radius), (x + radius, height, z + radius)), rgb


def _objects() -> list[tuple]:
    """The shapes: (hit function, its arguments, world bounds (lo, hi), RGB)."""
    out = [_box((-4.2, 0, -9.0), (-1.2, 2.8, -7.0), (214, 196, 160)),           # a house
           _box((-4.45, 2.8, -9.25), (-0.95, 3.15, -6.75), (150, 62, 50)),
           _box((-3.0, 0, -7.03), (-2.2, 2.0, -6.99), (110, 70, 45))]
    out += [_box((wx, 1.0, -7.03), (wx + 0.5, 1.8, -6.99), (60, 80, 110)) for wx in (-3.8, -1.9)]
    for tx, tz, size in ((3.5, -12.0, 1.6), (6.0, -8.0, 1.3), (1.6, -6.0, 1.1), (-6.0, -5.0, 1.2)):
        out += [_trunk(tx, tz, 0.12 * size, 2.3 * size, (95, 70, 50)),
                _sphere((tx, 2.7 * size, tz), 0.9 * size, (55, 110, 48)),
                _sphere((tx - 0.35 * size, 3.0 * size, tz + 0.3 * size), 0.5 * size, (80, 135, 60))]
    out.append(_box((-9.0, 0.72, -2.54), (9.0, 0.84, -2.46), (235, 235, 228)))   # fence rail
    out += [_box((px - 0.05, 0, -2.55), (px + 0.05, 1.0, -2.45), (245, 245, 238))
            for px in np.arange(-6.4, 6.41, 0.8)]
    out += [_box((1.9, 0, -1.7), (2.4, 0.45, -1.25), (170, 120, 70)),            # crates
            _box((2.0, 0.45, -1.6), (2.3, 0.75, -1.3), (185, 135, 80))]
    return out


def _environment(eye, d, grid):
    """Colour (N, 3), distance (N,) and is-floor (N,) of sky, hills and floor along rays."""
    elevation = d[:, 1]
    colour = _SKY_LOW + np.clip(elevation / 0.35, 0, 1)[:, None] * (_SKY_HIGH - _SKY_LOW)
    t_hill = (-60.0 - eye[2]) / np.minimum(d[:, 2], -1e-9)      # a backdrop 60 m away
    hx = eye[0] + t_hill * d[:, 0]
    hill = (d[:, 2] < 0) & (eye[1] + t_hill * d[:, 1] < 3 + 2.5 * np.sin(hx / 9) + 1.2 * np.sin(hx / 3.7 + 1))
    colour[hill] = [120.0, 150, 125]
    floor = elevation < -1e-4
    t_floor = np.where(floor, -eye[1] / np.minimum(elevation, -1e-4), 0.0)
    gx, gz = eye[0] + t_floor * d[:, 0], eye[2] + t_floor * d[:, 2]
    grass = np.array([88.0, 128, 60]) * (0.7 + 0.35 * _noise(gx * 1.5, gz * 1.5, grid)
                                         + 0.15 * _noise(gx * 7, gz * 7, grid.T))[:, None]
    tile = 0.5
    grout = np.minimum(np.abs(gx / tile - np.round(gx / tile)), np.abs(gz / tile - np.round(gz / tile))) < 0.04
    checker = ((np.floor(gx / tile) + np.floor(gz / tile)) % 2)[:, None]
    paving = np.where(grout[:, None], [95.0, 90, 85], (1 - checker) * [178.0, 170, 158] + checker * [150.0, 142, 132])
    ground = np.where((np.abs(gz) < _PATH_HALF_WIDTH)[:, None], paving, grass)
    colour = np.where(floor[:, None], ground, colour)
    t = np.where(floor, t_floor, np.where(hill, t_hill, np.inf))
    return colour, t, floor


def _pixel_rect(camera: Camera, lo, hi, margin: int, size: tuple[int, int]):
    """Canvas rows and columns (slices) that a world box can cover; None if off the canvas."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    if np.any(camera.depth(corners) <= 0):
        return slice(0, size[1]), slice(0, size[0])
    uv = camera.project(corners) + margin
    c0, r0 = np.floor(uv.min(axis=0)).astype(int) - 2
    c1, r1 = np.ceil(uv.max(axis=0)).astype(int) + 3
    c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, size[0]), min(r1, size[1])
    return None if c0 >= c1 or r0 >= r1 else (slice(r0, r1), slice(c0, c1))


def _rays(camera: Camera, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unit world directions (..., 3) through pixels (u, v) of ``camera``."""
    d = np.stack([(u - camera.cx) / camera.focal, (v - camera.cy) / camera.focal, np.ones_like(u)], axis=-1)
    d = d @ camera.rotation                         # camera → world (R^T d, as row vectors)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _background(camera: Camera, margin: int, rng: np.random.Generator,
                supersample: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scenery seen by ``camera`` on a canvas ``margin`` px larger on every side.

    Returns the canvas (h, w, 3) uint8 (``supersample``² rays a pixel) and, per canvas
    pixel, the x and z of the floor point it shows (NaN where it shows something else).
    """
    w, h = camera.width + 2 * margin, camera.height + 2 * margin
    eye = camera.position
    sub = (np.arange(supersample) + 0.5) / supersample - 0.5
    n_sub = supersample * supersample
    u = np.broadcast_to(np.arange(w)[None, :, None, None] + sub[None, None, None, :],
                        (h, w, supersample, supersample)).reshape(h, w, n_sub) - margin
    v = np.broadcast_to(np.arange(h)[:, None, None, None] + sub[None, None, :, None],
                        (h, w, supersample, supersample)).reshape(h, w, n_sub) - margin
    d = _rays(camera, u, v)                                        # (h, w, n_sub, 3)
    colour, t, floor = (a.reshape((h, w, n_sub) + a.shape[1:])
                        for a in _environment(eye, d.reshape(-1, 3), rng.random((64, 64))))
    for hit, args, (lo, hi), rgb in _objects():
        box = _pixel_rect(camera, lo, hi, margin, (w, h))
        if box is None:
            continue
        t_obj, normal = hit(eye, d[box].reshape(-1, 3), *args)
        nearer = (t_obj < t[box].reshape(-1)).reshape(t[box].shape)
        if np.any(nearer):
            light = 0.6 + 0.4 * np.clip(normal @ _SUN, 0, 1)
            shaded = (np.asarray(rgb, float) * light[:, None]).reshape(colour[box].shape)
            colour[box] = np.where(nearer[..., None], shaded, colour[box])
            t[box] = np.where(nearer, t_obj.reshape(nearer.shape), t[box])
            floor[box] &= ~nearer
    fade = np.clip(np.where(np.isfinite(t), t, 0) / 45.0, 0, 0.85)[..., None]
    colour = np.where(np.isfinite(t)[..., None], (1 - fade) * colour + fade * _HAZE, colour)
    canvas = np.clip(colour.mean(axis=2) + 0.5, 0, 255).astype(np.uint8)
    centre = d.mean(axis=2)                                        # ~ the pixel-centre ray
    t_floor = -eye[1] / np.minimum(centre[..., 1], -1e-9)
    seen = floor.all(axis=2) & (centre[..., 1] < 0)
    return (canvas, np.where(seen, eye[0] + t_floor * centre[..., 0], np.nan),
            np.where(seen, eye[2] + t_floor * centre[..., 2], np.nan))


def _with_shadow(canvas: np.ndarray, floor_x: np.ndarray, floor_z: np.ndarray, camera: Camera,
                 margin: int, root: np.ndarray) -> np.ndarray:
    """The canvas with a soft shadow on the floor under the walker (root ``x, z``)."""
    out = canvas.copy()
    box = _pixel_rect(camera, (root[0] - 0.7, 0, root[2] - 0.5), (root[0] + 0.7, 0, root[2] + 0.5),
                      margin, canvas.shape[1::-1])
    if box is not None:
        r2 = ((floor_x[box] - root[0]) / 0.32) ** 2 + ((floor_z[box] - root[2]) / 0.2) ** 2
        dark = 1 - 0.45 * np.exp(-np.nan_to_num(r2, nan=1e3) ** 2)
        out[box] = (out[box] * dark[..., None] + 0.5).astype(np.uint8)
    return out


def _warp(canvas: np.ndarray, inverse: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Bilinear perspective warp: output pixel (u, v) samples the canvas at ``inverse @ (u, v, 1)``."""
    from scipy.ndimage import map_coordinates

    w, h = size
    u, v = np.arange(w, dtype=np.float32)[None, :], np.arange(h, dtype=np.float32)[:, None]
    (a, b, c), (d, e, f), (g, k, m) = inverse.astype(np.float32)
    scale = 1 / (g * u + k * v + m)
    rows, cols = (d * u + e * v + f) * scale, (a * u + b * v + c) * scale
    out = np.empty((h, w, 3), np.uint8)
    for channel in range(3):
        map_coordinates(canvas[..., channel], [rows, cols], output=out[..., channel], order=1, mode="nearest")
    return out


def _body_texture() -> np.ndarray:
    """A knit-like fabric: stripes around and along each segment, for optical flow."""
    v, u = np.mgrid[0:64, 0:64] / 64.0
    stripes = 0.75 + 0.25 * np.sign(np.sin(2 * np.pi * 8 * v)) * (0.6 + 0.4 * np.cos(2 * np.pi * 6 * u))
    return np.repeat((np.clip(stripes, 0, 1) * 255).astype(np.uint8)[..., None], 3, axis=2)


def _frames(truth: DemoTruth):
    """Yield the RGB frames of the demo clip."""
    from .render import HumanoidScene

    margin = 24
    cam0 = truth.camera
    canvas, floor_x, floor_z = _background(cam0, margin, np.random.default_rng(_SEED + 1))
    k, k_inv = cam0.intrinsic_matrix, np.linalg.inv(cam0.intrinsic_matrix)
    shift = np.array([[1.0, 0, margin], [0, 1, margin], [0, 0, 1]])
    _, transforms = truth.motion.forward_kinematics()
    scene = HumanoidScene(truth.motion.skeleton, cam0, texture=_body_texture(), joint_markers=False)
    try:
        for i, cam in enumerate(truth.cameras):
            # frame i's pixel u sees the nominal camera's ray D^T K^-1 u (D: the shake's turn)
            turn = cam.rotation @ cam0.rotation.T
            shadowed = _with_shadow(canvas, floor_x, floor_z, cam0, margin, truth.motion.root_positions[i])
            frame = _warp(shadowed, shift @ k @ turn.T @ k_inv, cam0.size)
            scene.set_camera(cam)
            scene.set_pose(transforms[i])
            yield scene.render_over(frame)
    finally:
        scene.close()


# ----------------------------------------------------------------------------- cache
def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "humocap"


def _metadata() -> dict:
    return {"content_version": _CONTENT_VERSION, "width": DEMO_SIZE[0], "height": DEMO_SIZE[1],
            "fps": DEMO_FPS, "n_frames": DEMO_FRAMES}


def demo_video(path: str | os.PathLike | None = None) -> Path:
    """The demo clip: generated on first use (a few seconds), then read from the cache.

    Parameters
    ----------
    path : str or os.PathLike, optional
        Where the ``.mp4`` lives; default ``$XDG_CACHE_HOME/humocap/demo-walk-v1.mp4``
        (``~/.cache/humocap/...`` without ``XDG_CACHE_HOME``).  A ``.json`` file beside
        it records the content version; the clip is made again when either file is
        missing or the version differs.  Both are written atomically (a temporary file
        renamed into place), so an interrupted run never leaves a broken clip.

    Returns
    -------
    pathlib.Path
        The clip: 640×360, 25 fps, 120 frames (4.8 s), MPEG-4 Part 2 in .mp4.  :func:`demo_truth` is the
        motion and camera of every frame.

    Notes
    -----
    Needs ``humocap[render]`` (PyVista and OpenCV) and an off-screen OpenGL (see
    :mod:`humocap.render`) the first time.
    """
    from .video import write_video

    video = Path(path) if path is not None else _cache_dir() / _CACHE_NAME
    if video.suffix.lower() != ".mp4":
        raise HumocapError(f"path: the demo clip is an .mp4 file, got {video}")
    meta_path = video.with_suffix(".json")
    meta = _metadata()
    try:
        if video.is_file() and json.loads(meta_path.read_text()) == meta:
            return video
    except (OSError, ValueError):
        pass
    video.parent.mkdir(parents=True, exist_ok=True)
    write_video(video, _frames(demo_truth()), DEMO_FPS)            # atomic: a temporary file renamed
    atomic_write_text(meta_path, json.dumps(meta, indent=1) + "\n")
    return video
