"""The batch jobs: what each one takes, its parameters, its units of work, and the file it
writes per input (:class:`Job`, the registry :data:`JOBS`, :func:`register`).

A job is data plus a few module-level functions, so that adding one is a few lines::

    register(Job("detect", "videos → per-frame detection files", VIDEO_SUFFIXES, detect_write,
                 lambda stem, digest, p: f"{stem}.{digest}.detections.npz",
                 (Param("smooth", True, "the tracker's One-Euro smoothing"),),
                 modules=("humocap.detect.store",)))

with ``detect_write(out_path, input_path, params, results)`` calling the detector and
writing ``out_path`` atomically.  ``parts`` splits an input into units of work that may run
on different workers (a long video's chunks: ``(function, args)`` each, their results
handed to ``write`` in order); ``sources`` names the files whose content the result
depends on (a key file and the video it names, for ``check``); ``finish`` writes what is
made of all the results (the study's report).  ``detect`` and ``check`` need the
``detect`` extra and its models (``humocap models install``) on every worker.

Conventions: a task gets paths and plain parameters (JSON values), never a user's data;
the file it writes is replaced atomically (:mod:`humocap.io.files`) and holds no timing, so
that the same input and parameters give the same bytes wherever they ran.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HumocapError
from ..interpolation import METHODS
from ..io.files import atomic_write_text

__all__ = ["JOBS", "VIDEO_SUFFIXES", "Job", "Param", "get", "register", "stem"]

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v")
#: Suffixes a name loses to give an output's stem (the longest that matches).
_KNOWN = (".humocap.json",) + VIDEO_SUFFIXES + (".bvh", ".x3d", ".json")


def stem(path: str | os.PathLike) -> str:
    """A file's name without its known suffix (``walk.humocap.json`` → ``walk``)."""
    name = Path(path).name
    for s in sorted(_KNOWN, key=len, reverse=True):
        if name.lower().endswith(s):
            return name[: -len(s)]
    return Path(name).stem


@dataclass(frozen=True)
class Param:
    """A job's parameter: its name (``--name-with-dashes`` on the command line), default,
    help, and ``choices`` if any.  A tuple default makes a comma-separated option of its
    elements' type; a bool default a flag."""

    name: str
    default: Any
    help: str
    choices: tuple | None = None
    kind: type | None = None          # the type of a tuple's elements or of a None default

    def check(self, value: Any) -> Any:
        """``value`` as this parameter's JSON-able type, or HumocapError naming it."""
        d = self.default
        try:
            if isinstance(d, bool):
                if not isinstance(value, bool):
                    raise TypeError
                out = value
            elif isinstance(d, tuple):
                kind = self.kind or (type(d[0]) if d else str)
                items = value.split(",") if isinstance(value, str) else list(value)
                out = [kind(x) for x in items if not (isinstance(x, str) and not x.strip())]
            elif d is None:
                out = None if value in (None, "") else (self.kind or str)(value)
            else:
                out = type(d)(value)
        except (TypeError, ValueError):
            raise HumocapError(f"{self.name}: expected {self.describe()}, got {value!r}") from None
        if self.choices is not None:
            for v in out if isinstance(out, list) else [out]:
                if v not in self.choices:
                    raise HumocapError(f"{self.name}: expected one of {', '.join(map(str, self.choices))}, "
                                       f"got {v!r}")
        return out

    def describe(self) -> str:
        d = self.default
        if isinstance(d, bool):
            return "true or false"
        if isinstance(d, tuple):
            return f"a comma-separated list of {(self.kind or (type(d[0]) if d else str)).__name__}"
        return (self.kind or type(d)).__name__ if d is not None else (self.kind or str).__name__


def _one_part(path: str, params: dict) -> list:
    return []


def _own_file(path: str, params: dict) -> list[str]:
    return [path]


@dataclass(frozen=True)
class Job:
    """A kind of batch work (see the module notes).

    ``write(out_path, input_path, params, results)`` runs on a worker, writes
    ``out_path`` atomically and returns a small JSON-able summary; ``output(stem, digest,
    params)`` names that file; ``parts(input_path, params)`` gives the units of work whose
    results ``write`` receives (default none: ``write`` does it all); ``sources(input_path,
    params)`` the files hashed into the name (default the input); ``finish(items, out,
    params, result)`` runs once at the end over the done and skipped items and returns
    the files it wrote; ``modules`` are imported by the workers of a LocalCluster that
    :func:`humocap.batch.run` starts, as they start (so that no task pays for them)."""

    name: str
    help: str
    suffixes: tuple[str, ...]
    write: Callable[[str, str, dict, list], dict]
    output: Callable[[str, str, dict], str]
    params: tuple[Param, ...] = ()
    parts: Callable[[str, dict], list] = _one_part
    sources: Callable[[str, dict], list[str]] = _own_file
    finish: Callable[..., list[Path]] | None = None
    modules: tuple[str, ...] = ()

    def check(self, params: dict | None) -> dict:
        """All of this job's parameters, defaults filled in, checked (HumocapError)."""
        params = dict(params or {})
        known = {p.name: p for p in self.params}
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise HumocapError(f"{self.name}: unknown parameter(s) {', '.join(unknown)}; expected "
                               f"{', '.join(known) or 'none'}")
        return {n: p.check(params.get(n, p.default)) for n, p in known.items()}

    def accepts(self, path: str | os.PathLike) -> bool:
        return Path(path).name.lower().endswith(self.suffixes)


JOBS: dict[str, Job] = {}


def register(job: Job) -> Job:
    """Add (or replace) a job of the registry under its name; returns it."""
    JOBS[job.name] = job
    return job


def get(name: str) -> Job:
    """The job called ``name``, or HumocapError listing the jobs there are."""
    try:
        return JOBS[name]
    except KeyError:
        raise HumocapError(f"job: expected one of {', '.join(sorted(JOBS))}, got {name!r}") from None


def _write_json(path: str, doc: dict) -> None:
    atomic_write_text(path, json.dumps(doc, sort_keys=True, indent=1) + "\n")


# ----------------------------------------------------------------------------- study
def _study_settings(params: dict) -> tuple:
    everys = tuple(sorted({int(e) for e in params["everys"]} | {int(params["every"])}))
    methods = tuple(params["methods"])
    advice = tuple((float(b), m) for b in params["bounds"] for m in methods)
    return everys, methods, params["resample_fps"] or None, advice, not params["keep_glitches"]


def study_parts(path: str, params: dict) -> list:
    from ..study.run import clip_parts
    return clip_parts(path, *_study_settings(params))


def study_write(out_path: str, path: str, params: dict, results: list) -> dict:
    """Write one clip's studies (:mod:`humocap.study.records`)."""
    from ..study import records
    from ..study.run import assemble_clip
    studies = assemble_clip(path, results)
    atomic_write_text(out_path, records.dumps(studies))
    return {"clips": [c.name for c in studies], "cpu_seconds": sum(c.cpu_seconds for c in studies)}


def study_finish(items: Sequence, out: Path, params: dict, result) -> list[Path]:
    """The study's report (``study.md``) over every clip done or skipped."""
    from ..study import records
    from ..study.command import find_manifest
    from ..study.report import read_credits, to_markdown
    from ..study.run import StudyResult
    clips = []
    for item in items:
        studies = records.load(out / item.output, source=item.input)
        cpu = (item.summary or {}).get("cpu_seconds", 0.0)
        for cs in studies:
            cs.cpu_seconds = cpu / len(studies)
        clips += studies
    if not clips:
        return []
    everys, methods, fps, _, exclude = _study_settings(params)
    study = StudyResult(clips, everys, methods, tuple(float(b) for b in params["bounds"]), fps, exclude,
                        result.seconds, int(params["every"]), result.workers)
    manifest = find_manifest([i.input for i in items])
    credits = read_credits(manifest) if manifest else None
    report = out / "study.md"
    atomic_write_text(report, to_markdown(study, command=f"humocap batch study ({len(items)} clips)",
                                          credits=credits))
    return [report]


def _study_params() -> tuple[Param, ...]:
    from ..study.run import DEFAULT_BOUNDS_DEG, DEFAULT_EVERYS, METHOD_EVERY
    return (Param("every", METHOD_EVERY, "the key spacing the report speaks of"),
            Param("everys", DEFAULT_EVERYS, "key spacings to study"),
            Param("methods", METHODS, "interpolation methods", choices=METHODS),
            Param("bounds", DEFAULT_BOUNDS_DEG, "error bounds (degrees) for suggest_keys vs uniform",
                  kind=float),
            Param("resample_fps", 30.0, "also study clips faster than this at this rate (0: no)"),
            Param("keep_glitches", False, "measure the joints that flip between frames too"))


# ----------------------------------------------------------------------------- export
EXPORT_TO = ("bvh", "glb", "gltf", "x3d", "wrl", "csv", "mp4", "avi")


def _video_of(keys_path: str) -> str:
    from ..motion import KeyframeSet
    keys = KeyframeSet.load(keys_path)
    video = (keys.video or {}).get("path") if isinstance(keys.video, dict) else None
    if not video:
        raise HumocapError(f"{keys_path}: names no video to draw over (an overlay needs the key "
                           "file's video)")
    p = Path(video)
    return str(p if p.is_absolute() else Path(keys_path).parent / p)


def export_sources(path: str, params: dict) -> list[str]:
    if params["to"] in ("mp4", "avi"):
        if not path.lower().endswith(".json"):
            raise HumocapError(f"{path}: an overlay video is drawn from a key file (.humocap.json)")
        return [path, _video_of(path)]
    return [path]


def export_write(out_path: str, path: str, params: dict, results: list) -> dict:
    """What ``humocap export`` (or, for a video, ``humocap render``) writes, to out_path."""
    import argparse

    from .. import cli
    quiet = io.StringIO()
    with contextlib.redirect_stderr(quiet):             # the commands' step messages
        if params["to"] in ("mp4", "avi"):
            cli.cmd_render(argparse.Namespace(keys=path, video=_video_of(path), to=out_path,
                                              view=params["view"], method=params["method"],
                                              codec=params["codec"], opacity=1.0))
        else:
            cli.cmd_export(argparse.Namespace(input=path, to=out_path, method=params["method"],
                                              up_axis=params["up_axis"]))
    return {"bytes": os.path.getsize(out_path)}


# ----------------------------------------------------------------------------- suggest
def suggest_write(out_path: str, path: str, params: dict, results: list) -> dict:
    """Suggested keys: :func:`humocap.advice.suggest_keys` of a clip (its glitch joints
    left out unless ``keep_glitches``), or :func:`humocap.flow.find_video_keys` of a video."""
    doc: dict[str, Any] = {"format": "humocap-suggested-keys", "version": 1, "input": Path(path).name}
    if path.lower().endswith(".bvh"):
        from ..advice import suggest_keys
        from ..study.run import glitch_joints, load_clip
        _, motion = load_clip(path)
        skip = set() if params["keep_glitches"] else set(glitch_joints(motion))
        joints = [j for j in range(len(motion.skeleton)) if j not in skip]
        frames = suggest_keys(motion, params["max_error"], params["method"], joints=joints)
        doc.update(kind="mocap", fps=motion.fps, n_frames=len(motion), method=params["method"],
                   max_error_deg=params["max_error"], frames=[int(f) for f in frames],
                   excluded_joints=[motion.skeleton.joint_names[j] for j in sorted(skip)])
    else:
        from ..flow import find_video_keys
        cands, profile = find_video_keys(path, step=params["step"], max_width=params["max_width"],
                                         min_gap_s=params["min_gap_s"])
        doc.update(kind="video", fps=profile.fps, n_frames=profile.n_frames,
                   frames=[int(c.frame) for c in cands], candidates=[c.to_json() for c in cands])
    _write_json(out_path, doc)
    return {"keys": len(doc["frames"])}


# ----------------------------------------------------------------------------- detect, check
def detect_write(out_path: str, path: str, params: dict, results: list) -> dict:
    """The detector over every frame of a video (:func:`humocap.detect.track_video`, at the
    video's frame rate), stored as :func:`humocap.detect.save_detections` writes it."""
    from ..detect.store import save_detections, track_video
    from ..video import VideoSource
    with VideoSource(path) as video:
        det = track_video(video, fps=video.fps, smooth=params["smooth"])
    save_detections(det, out_path)
    return {"frames": len(det), "found": int(det.found.sum())}


def check_sources(path: str, params: dict) -> list[str]:
    return [path, _video_of(path)]


def check_write(out_path: str, path: str, params: dict, results: list) -> dict:
    """The in-betweens of a key file checked against the detector on its video
    (:func:`humocap.detect.check_against_video`): per frame the error, the go-to list."""
    from ..detect.check import check_against_video
    from ..motion import KeyframeSet
    from ..video import VideoSource
    keys = KeyframeSet.load(path)
    with VideoSource(_video_of(path)) as video:
        check = check_against_video(keys, video, params["method"], threshold_px=params["threshold_px"],
                                    min_visibility=params["min_visibility"])
    error = check.frame_error
    doc = {"format": "humocap-check", "version": 1, "input": Path(path).name, "method": check.method,
           "threshold_px": check.threshold_px, "key_frames": list(check.key_frames),
           "median_px": check.median_error(), "summary": check.summary(),
           "frames": [int(f) for f in check.frames],
           "frame_error_px": [round(float(e), 3) if np.isfinite(e) else None for e in error],
           "flags": [f.to_dict() for f in check.flags]}
    _write_json(out_path, doc)
    return {"median_px": doc["median_px"], "keys_to_add": len(check.suggested_keys)}


def _register_builtin() -> None:
    register(Job("study", "mocap clips → the key-frame study's tables (per clip, then study.md)",
                 (".bvh",), study_write, lambda s, d, p: f"{s}.{d}.study.json", _study_params(),
                 parts=study_parts, finish=study_finish,
                 modules=("humocap.study.run", "humocap.study.records")))
    register(Job("export", "key files or BVH → BVH, glTF, X3D, VRML, CSV, or an overlay video",
                 (".humocap.json", ".json", ".bvh", ".x3d"), export_write,
                 lambda s, d, p: f"{s}.{d}.{p['to']}",
                 (Param("to", "glb", "output format", choices=EXPORT_TO),
                  Param("method", "slerp", "interpolation between keys", choices=METHODS),
                  Param("up_axis", "y", "of an input BVH", choices=("y", "z")),
                  Param("view", "skeleton", "of an overlay video", choices=("skeleton", "mesh")),
                  Param("codec", None, "of an overlay video (default: by its suffix)",
                        choices=(None, "mpeg4", "h264", "mjpeg"))),
                 sources=export_sources, modules=("humocap.cli",)))
    register(Job("suggest", "mocap or video → suggested key frames (a JSON per input)",
                 (".bvh",) + VIDEO_SUFFIXES, suggest_write, lambda s, d, p: f"{s}.{d}.keys.json",
                 (Param("max_error", 5.0, "mocap: the error bound, degrees"),
                  Param("method", "slerp", "mocap: interpolation the keys are for", choices=METHODS),
                  Param("keep_glitches", False, "mocap: bound the joints that flip between frames too"),
                  Param("min_gap_s", 0.3, "video: candidates closer than this are one"),
                  Param("step", 1, "video: analyse every STEP-th frame"),
                  Param("max_width", 320, "video: analysis width, px")),
                 modules=("humocap.advice", "humocap.study.run")))
    register(Job("detect", "videos → BlazePose's landmarks in every frame (a .npz per video)",
                 VIDEO_SUFFIXES, detect_write, lambda s, d, p: f"{s}.{d}.detections.npz",
                 (Param("smooth", True, "the tracker's One-Euro smoothing"),),
                 modules=("humocap.detect.store",)))
    register(Job("check", "key files + their videos → where the in-betweens leave the person (a JSON each)",
                 (".humocap.json", ".json"), check_write, lambda s, d, p: f"{s}.{d}.check.json",
                 (Param("method", "slerp", "interpolation between keys", choices=METHODS),
                  Param("threshold_px", 30.0, "a frame further than this from the person is flagged"),
                  Param("min_visibility", 0.5, "landmarks less visible than this do not count")),
                 sources=check_sources, modules=("humocap.detect.check",)))


_register_builtin()
