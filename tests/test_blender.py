"""Blender as a real client of humocap's BVH and glTF files.

One headless Blender run (``tests/blender/sample_motion.py``) imports every file with
Blender's own importers and reports each joint's world position at every frame; the
tests compare those with humocap's ``Motion.joint_positions()`` to 1e-4 × the
skeleton's height.  Blender is required, never skipped (CI installs it): Debian packages
``blender`` and ``python3-numpy`` (Blender's glTF importer imports numpy, which Debian's
``blender`` package does not pull in).

Axis mappings found (Blender 3.4.1, Debian):

* **BVH import** with ``axis_forward="-Z", axis_up="Y"``: a joint at humocap's (x, y, z)
  has its bone head at Blender world **(x, -z, y)** (+Y up becomes +Z up; the figure's
  front, +Z, becomes -Y, Blender's front view).  The conversion is baked into the bones:
  the armature object's matrix is the identity, scale 1 (humocap writes metres).  File
  frame ``i`` is Blender frame ``1 + i`` (the importer's ``frame_start=1``).
* **BVH export** (``export_anim.bvh``) writes Blender's world, Z up, six channels on
  every joint, Frame Time ``1 / scene fps``: humocap reads it back with ``up_axis="z"``,
  whose map (x, y, z) → (x, z, -y) undoes the import's.
* **glTF import**: node origins map the same way, (x, y, z) → **(x, -z, y)** (the
  importer converts every node's translation and rotation).  humocap's files have no
  skin, so Blender makes no bones: each joint node becomes an object of its name (an
  empty, or a mesh where a segment is drawn), parented as the joints are, animated by
  quaternion F-curves keyed at ``time * scene fps`` (glTF time ``i / fps`` = frame ``i``
  once the scene's fps is the file's).  Between keys Blender interpolates those F-curves
  component by component (nlerp), not by slerp as glTF specifies: a file of sparse keys
  replays in Blender exactly at the keys and as nlerp between them.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_gltf import GltfFile, cmu_walk, humanoid_keys, node_positions, stretch_motion

from humocap import Motion, Skeleton
from humocap.io import bvh, gltf

SCRIPT = Path(__file__).resolve().parent / "blender" / "sample_motion.py"
INSTALL = "apt-get install -y blender python3-numpy"
TOLERANCE = 1e-4                       # × the skeleton's height
MEASURED: dict[str, float] = {}        # case → max error / height, printed by the tests


def blender_from_humocap(p: np.ndarray) -> np.ndarray:
    """Blender's Z-up world position of humocap's Y-up (x, y, z): (x, -z, y)."""
    return p[..., [0, 2, 1]] * np.array([1.0, -1.0, 1.0])


def cases() -> dict[str, tuple[Skeleton, Motion]]:
    """The motions sent through Blender: all their frames are compared."""
    sk = Skeleton.humanoid()
    return {"humanoid": (sk, humanoid_keys().interpolate("slerp")),
            "stretch": (sk, stretch_motion()),      # position channels on non-root joints
            "cmu_walk": cmu_walk()}                 # 994 frames at 120 fps, 31 joints


@pytest.fixture(scope="module")
def blender(tmp_path_factory) -> dict:
    """Write every file, run Blender once on all of them, return its report per job."""
    exe = shutil.which("blender")
    if exe is None:
        pytest.fail(f"blender is not on PATH: the Blender tests need it (Debian: {INSTALL})")
    folder = tmp_path_factory.mktemp("blender")
    jobs = []
    for name, (sk, motion) in cases().items():
        frames = list(range(len(motion)))
        common = {"joints": list(sk.joint_names), "frames": frames, "fps": motion.fps}
        bvh.save(folder / f"{name}.bvh", sk, motion)
        jobs.append({"name": f"{name}.bvh", "kind": "bvh", "path": str(folder / f"{name}.bvh"),
                     "export_bvh": str(folder / f"{name}.blender.bvh"), **common})
        suffix = ".gltf" if name == "humanoid" else ".glb"        # both flavours through Blender
        gltf.save(folder / f"{name}{suffix}", sk, motion)
        jobs.append({"name": f"{name}.gltf", "kind": "gltf", "path": str(folder / f"{name}{suffix}"),
                     **common})
    keys = humanoid_keys()
    gltf.save(folder / "keys.glb", keys.skeleton, keys)
    jobs.append({"name": "keys.glb", "kind": "gltf", "path": str(folder / "keys.glb"),
                 "joints": list(keys.skeleton.joint_names), "frames": list(range(keys.n_frames)),
                 "fps": keys.fps})
    (folder / "jobs.json").write_text(json.dumps(jobs))
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}  # Blender's own Python
    run = subprocess.run([exe, "-b", "--factory-startup", "--python-exit-code", "1",
                          "--python", str(SCRIPT), "--", str(folder / "jobs.json"),
                          str(folder / "out.json")],
                         capture_output=True, text=True, timeout=600, env=env)
    if run.returncode != 0 or not (folder / "out.json").is_file():
        pytest.fail(f"Blender failed ({run.returncode}):\n{run.stdout[-3000:]}\n{run.stderr[-3000:]}")
    return {"folder": folder, "results": json.loads((folder / "out.json").read_text())}


def result(blender: dict, job: str) -> dict:
    r = blender["results"][job]
    if "error" in r:
        pytest.fail(f"Blender failed on {job}:\n{r['error']}")
    return r


def check(label: str, got: np.ndarray, want: np.ndarray, height: float) -> None:
    err = float(np.abs(got - want).max())
    MEASURED[label] = err
    print(f"{label}: max joint position error {err:.2e} m = {err / height:.1e} × height "
          f"({got.shape[0]} frames × {got.shape[1]} joints)")
    assert got.shape == want.shape
    assert err <= TOLERANCE * height, f"{label}: {err:.3g} m > {TOLERANCE} × {height:.3f} m"


# ============================================================================ BVH
@pytest.mark.parametrize("name", ["humanoid", "stretch", "cmu_walk"])
def test_blender_imports_humocap_bvh_to_the_same_joint_positions(blender, name):
    sk, motion = cases()[name]
    r = result(blender, f"{name}.bvh")
    np.testing.assert_allclose(r["armature_matrix_world"], np.eye(4), atol=1e-12)
    assert r["bone_count"] == len(sk) and r["scene_fps"] == motion.fps
    check(f"Blender BVH import, {name}", np.array(r["positions"]),
          blender_from_humocap(motion.joint_positions()), sk.height)


@pytest.mark.parametrize("name", ["humanoid", "stretch", "cmu_walk"])
def test_humocap_reads_the_bvh_blender_exports(blender, name):
    sk, motion = cases()[name]
    result(blender, f"{name}.bvh")
    back_sk, back = bvh.load(blender["folder"] / f"{name}.blender.bvh", up_axis="z")
    assert back_sk.joint_names == sk.joint_names
    assert back.fps == motion.fps and len(back) == len(motion)
    check(f"Blender BVH export → humocap, {name}", back.joint_positions(), motion.joint_positions(),
          sk.height)


# ============================================================================ glTF
@pytest.mark.parametrize("name", ["humanoid", "stretch", "cmu_walk"])
def test_blender_imports_humocap_gltf_to_the_same_joint_positions(blender, name):
    sk, motion = cases()[name]
    r = result(blender, f"{name}.gltf")
    assert r["bone_count"] == 0                                  # no skin: objects, not bones
    drawn = sk.segment_radii > 0
    assert [r["object_types"][n] for n in sk.joint_names] == ["MESH" if d else "EMPTY" for d in drawn]
    check(f"Blender glTF import, {name}", np.array(r["positions"]),
          blender_from_humocap(motion.joint_positions()), sk.height)


def test_blender_replays_sparse_gltf_keys_exactly_at_the_keys(blender):
    """At the written keys Blender shows humocap's pose; between them it nlerps the keys."""
    keys = humanoid_keys()
    sk = keys.skeleton
    got = np.array(result(blender, "keys.glb")["positions"])          # every frame
    slerp = blender_from_humocap(keys.interpolate("slerp").joint_positions())
    check("Blender glTF import, sparse keys, at the keys", got[keys.frames], slerp[keys.frames],
          sk.height)
    f = GltfFile(blender["folder"] / "keys.glb")
    frames = np.arange(keys.n_frames)
    nlerp = blender_from_humocap(node_positions(f, frames / keys.fps, rotation_rule="nlerp"))
    check("Blender glTF import, sparse keys, every frame vs nlerp of the keys", got, nlerp, sk.height)
    print(f"  (Blender's nlerp between keys is up to {np.abs(got - slerp).max() * 1000:.1f} mm "
          "from glTF's slerp, which humocap's keys are written for)")
