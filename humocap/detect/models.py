"""BlazePose's two model files: install them from MediaPipe's wheel, find them, check them.

One job: the ``.tflite`` files the detector runs, which humocap never commits or vendors.
``humocap models install`` (:func:`install_models`) downloads the PyPI wheel of
``mediapipe==0.10.21`` with the running Python's pip (the package registry, as for any other
package; mediapipe itself is not installed, it cannot live beside numpy 2), takes the two
files out of it (``zipfile``), checks their SHA-256 digests and writes them atomically into
the user's cache folder (:func:`models_dir`; ``HUMOCAP_MODELS_DIR`` overrides it, e.g. for
a CI cache).  The files are byte-identical in every platform's wheel of that release.

Loading (:func:`load_model`) checks every file before use: a missing file says which command
installs it; a file whose digest differs is reported by name, as corrupt, or, when it is a
working model whose tensors have other shapes, as built for another version.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import HumocapError
from ..io.files import atomic_write_bytes

__all__ = ["MEDIAPIPE_VERSION", "MODELS", "INSTALL_COMMAND", "ModelFile", "ModelError",
           "models_dir", "model_path", "install_models", "load_model", "check_model"]

#: The MediaPipe release whose wheel holds the models (and whose graph parameters the
#: pipeline follows).
MEDIAPIPE_VERSION = "0.10.21"

#: What a user runs to get the models.
INSTALL_COMMAND = "humocap models install"

#: The pip command that fetches the wheel (any platform's wheel holds the same files).
PIP_DOWNLOAD = ("download", f"mediapipe=={MEDIAPIPE_VERSION}", "--no-deps", "--only-binary=:all:",
                "--python-version", "3.12", "--platform", "manylinux_2_28_x86_64")


class ModelError(HumocapError):
    """A model file that is missing, corrupt or built for another version."""


@dataclass(frozen=True)
class ModelFile:
    """One model: its file name, where it sits in the wheel, its digest and tensor shapes."""

    name: str
    member: str
    sha256: str
    inputs: tuple[tuple[int, ...], ...]
    outputs: tuple[tuple[int, ...], ...]


#: The two models, by role.  Digests computed from the 0.10.21 wheel's files.
MODELS = {
    "detector": ModelFile(
        "pose_detection.tflite", "mediapipe/modules/pose_detection/pose_detection.tflite",
        "9ba9dd3d42efaaba86b4ff0122b06f29c4122e756b329d89dca1e297fd8f866c",
        inputs=((1, 224, 224, 3),), outputs=((1, 2254, 12), (1, 2254, 1))),
    "landmarks": ModelFile(
        "pose_landmark_full.tflite", "mediapipe/modules/pose_landmark/pose_landmark_full.tflite",
        "e9a5c5cb17f736fafd4c2ec1da3b3d331d6edbe8a0d32395855aeb2cdfd64b9f",
        inputs=((1, 256, 256, 3),),
        outputs=((1, 195), (1, 1), (1, 256, 256, 1), (1, 64, 64, 39), (1, 117))),
}


def models_dir() -> Path:
    """Where the models live: ``$HUMOCAP_MODELS_DIR``, else the user's cache folder
    (platformdirs: ``~/.cache/humocap/models/mediapipe-0.10.21`` on Linux)."""
    env = os.environ.get("HUMOCAP_MODELS_DIR")
    if env:
        return Path(env).expanduser()
    import platformdirs
    return Path(platformdirs.user_cache_dir("humocap")) / "models" / f"mediapipe-{MEDIAPIPE_VERSION}"


def _role(role: str) -> ModelFile:
    if role not in MODELS:
        raise HumocapError(f"model: expected one of {', '.join(MODELS)}, got {role!r}")
    return MODELS[role]


def model_path(role: str, directory: str | os.PathLike | None = None) -> Path:
    """The file of model ``role`` ("detector" or "landmarks"); a :class:`ModelError` that
    says how to install it when it is missing."""
    spec = _role(role)
    path = (Path(directory) if directory is not None else models_dir()) / spec.name
    if not path.is_file():
        raise ModelError(f"{path}: the BlazePose {role} model is not installed; run "
                         f"`{INSTALL_COMMAND}` (it downloads MediaPipe {MEDIAPIPE_VERSION}'s wheel "
                         "from PyPI and keeps only the two model files)")
    return path


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _interpreter_class():
    try:
        from ai_edge_litert.interpreter import Interpreter
    except ImportError:
        raise HumocapError("humocap.detect runs the models with ai-edge-litert, which is not installed: "
                           "pip install 'humocap[detect]'") from None
    return Interpreter


@contextlib.contextmanager
def _native_stderr_quiet():
    """The runtime's C++ logger writes "INFO: Created TensorFlow Lite XNNPACK delegate for
    CPU." to file descriptor 2 when a model's tensors are allocated, and no API of the
    Python package turns it off; a notebook shows it as a red stderr line.  Descriptor 2 goes
    to the null device meanwhile (a fraction of a second, once per model; anything another
    thread writes to it then is lost)."""
    try:
        saved = os.dup(2)
    except OSError:                                # no descriptor 2: nothing to quiet
        yield
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        sys.stderr.flush()
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)


def _interpreter(content: bytes, num_threads: int | None, interpreter_class):
    with _native_stderr_quiet():
        interpreter = interpreter_class(model_content=content, num_threads=num_threads)
        interpreter.allocate_tensors()
    return interpreter


def _shapes(details) -> tuple[tuple[int, ...], ...]:
    return tuple(tuple(int(n) for n in d["shape"]) for d in details)


def check_model(role: str, path: str | os.PathLike, data: bytes | None = None,
                num_threads: int | None = None):
    """Check ``path`` as model ``role`` and return its ready interpreter.

    Raises :class:`ModelError` naming the file: a digest mismatch (corrupt), or tensor
    shapes other than this release's (built for another version)."""
    spec = _role(role)
    path = Path(path)
    content = path.read_bytes() if data is None else data
    digest = _digest(content)
    interpreter_class = _interpreter_class()
    try:
        interpreter = _interpreter(content, num_threads, interpreter_class)
    except (ValueError, RuntimeError) as exc:
        raise ModelError(f"{path}: not a usable model file (SHA-256 {digest[:12]}…, expected "
                         f"{spec.sha256[:12]}… for MediaPipe {MEDIAPIPE_VERSION}'s {spec.name}); "
                         f"the file is corrupt: run `{INSTALL_COMMAND}` again ({exc})") from None
    inputs, outputs = _shapes(interpreter.get_input_details()), _shapes(interpreter.get_output_details())
    if inputs != spec.inputs or sorted(outputs) != sorted(spec.outputs):
        raise ModelError(f"{path}: a model built for another version: its tensors are in {list(inputs)}, "
                         f"out {list(outputs)}; humocap's {role} pipeline expects MediaPipe "
                         f"{MEDIAPIPE_VERSION}'s {spec.name} (in {list(spec.inputs)}, out "
                         f"{list(spec.outputs)}); run `{INSTALL_COMMAND}`")
    if digest != spec.sha256:
        raise ModelError(f"{path}: SHA-256 digest {digest} differs from {spec.sha256}, MediaPipe "
                         f"{MEDIAPIPE_VERSION}'s {spec.name}: the file is corrupt or another build; "
                         f"run `{INSTALL_COMMAND}` again")
    return interpreter


def load_model(role: str, directory: str | os.PathLike | None = None, *, num_threads: int | None = None):
    """The checked interpreter (ai_edge_litert) of model ``role`` from ``directory``
    (default :func:`models_dir`)."""
    return check_model(role, model_path(role, directory), num_threads=num_threads)


def _installed(directory: Path) -> bool:
    for spec in MODELS.values():
        path = directory / spec.name
        if not path.is_file() or _digest(path.read_bytes()) != spec.sha256:
            return False
    return True


def install_models(directory: str | os.PathLike | None = None, *, wheel: str | os.PathLike | None = None,
                   force: bool = False, echo: Callable[[str], None] = print) -> dict[str, Path]:
    """Install the two models into ``directory`` (default :func:`models_dir`); return their paths.

    ``wheel``: a ``mediapipe-0.10.21-*.whl`` already on disk (no download).  Files already
    there with the right digests are kept unless ``force``."""
    target = Path(directory) if directory is not None else models_dir()
    paths = {role: target / spec.name for role, spec in MODELS.items()}
    if not force and _installed(target):
        echo(f"models already installed in {target} (digests checked)")
        return paths
    with tempfile.TemporaryDirectory(prefix="humocap-models-") as tmp:
        if wheel is None:
            cmd = [sys.executable, "-m", "pip", *PIP_DOWNLOAD, "-d", tmp, "--quiet"]
            echo(f"downloading mediapipe=={MEDIAPIPE_VERSION}'s wheel from PyPI (about 35 MB): "
                 f"pip {' '.join(PIP_DOWNLOAD)}")
            done = subprocess.run(cmd, capture_output=True, text=True, check=False)
            found = sorted(Path(tmp).glob("mediapipe-*.whl"))
            if "No module named pip" in (done.stderr or ""):
                raise ModelError(f"{sys.executable} has no pip to download mediapipe=={MEDIAPIPE_VERSION}'s "
                                 f"wheel with: run `{sys.executable} -m ensurepip`, or download the wheel "
                                 f"elsewhere (pip {' '.join(PIP_DOWNLOAD)} -d DIR) and pass it with --wheel")
            if done.returncode != 0 or not found:
                tail = "\n".join((done.stderr or done.stdout).strip().splitlines()[-5:])
                raise ModelError(f"pip could not download mediapipe=={MEDIAPIPE_VERSION} (exit "
                                 f"{done.returncode}): {tail or 'no wheel written'}; check the network "
                                 "or pip's index settings, or pass a wheel you downloaded with --wheel")
            wheel = found[0]
        wheel = Path(wheel)
        try:
            archive = zipfile.ZipFile(wheel)
        except (OSError, zipfile.BadZipFile) as exc:
            raise ModelError(f"{wheel}: not a readable wheel ({exc})") from None
        with archive:
            blobs = {}
            for role, spec in MODELS.items():
                try:
                    data = archive.read(spec.member)
                except KeyError:
                    raise ModelError(f"{wheel}: has no {spec.member}; expected mediapipe=={MEDIAPIPE_VERSION}'s "
                                     "wheel") from None
                if _digest(data) != spec.sha256:
                    raise ModelError(f"{wheel}: its {spec.member} has SHA-256 {_digest(data)}, expected "
                                     f"{spec.sha256} (mediapipe=={MEDIAPIPE_VERSION})")
                blobs[role] = data
    target.mkdir(parents=True, exist_ok=True)
    for role, data in blobs.items():
        atomic_write_bytes(paths[role], data)
        echo(f"{role}: {paths[role]} ({len(data) / 1e6:.1f} MB, SHA-256 {MODELS[role].sha256[:12]}… checked)")
    echo(f"models installed in {target}")
    return paths
