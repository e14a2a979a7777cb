"""The package stays light, and the `humocap` command speaks clearly."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

import humocap
from humocap import KeyframeSet, Pose, Skeleton
from humocap.cli import main


def test_import_humocap_loads_no_gui_video_or_plotting_library():
    code = ("import sys, humocap; heavy = [m for m in ('cv2', 'pyvista', 'vtk', 'ipywidgets', "
            "'matplotlib', 'trame') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_public_api_names():
    for name in ("Skeleton", "Pose", "Motion", "KeyframeSet", "forward_kinematics"):
        assert hasattr(humocap, name)
    from humocap.interpolation import METHODS, angular_speed, interpolate_rotations, nlerp, slerp  # noqa: F401
    from humocap.rotations import (euler_from_quat, quat_angle, quat_apply, quat_from_axis_angle,  # noqa: F401
                                   quat_from_euler, quat_multiply)
    assert METHODS == ("euler", "axis_angle", "nlerp", "slerp", "spline")


def test_check_command_lists_warnings(tmp_path, capsys):
    sk = Skeleton.humanoid()
    keys = KeyframeSet(sk, fps=25, n_frames=100)
    keys.set(0, Pose.rest(sk))
    e = np.zeros((len(sk), 3))
    e[0] = [250, 0, 0]                                                # heading, YXZ
    keys.set(60, Pose.from_euler(sk, sk.offsets[0], e, degrees=True))
    path = tmp_path / "k.humocap.json"
    keys.save(path)
    assert main(["check", str(path)]) == 1
    out = capsys.readouterr().out
    assert "2 keys (frames 0–60) of 100 frames at 25 fps" in out
    assert "over_half_turn" in out and "frame 30" in out


def test_check_command_reports_a_bad_file_without_a_traceback(tmp_path, capsys):
    path = tmp_path / "broken.humocap.json"
    path.write_text(json.dumps({"format": "humocap-keyframes", "version": 1, "fps": "fast"}))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("humocap: error:") and "broken.humocap.json" in err and "'fps'" in err
    assert "Traceback" not in err


def test_console_script_is_installed():
    exe = shutil.which("humocap", path=str(Path(sys.executable).parent))
    assert exe, "the humocap console command is not installed beside this Python"
    out = subprocess.run([exe, "--version"], capture_output=True, text=True)
    assert out.stdout.strip() == f"humocap {humocap.__version__}"


def test_export_command_writes_every_format(tmp_path, capsys):
    from humocap.io import bvh, hanim
    from humocap.io.table import load_csv
    sk = Skeleton.humanoid()
    keys = KeyframeSet(sk, fps=25, n_frames=30)
    keys.set(0, Pose.rest(sk))
    keys.set(29, Pose.rest(sk).with_joint(sk, "l_elbow", [-80, 0, 0], degrees=True))
    src = tmp_path / "k.humocap.json"
    keys.save(src)
    expected = keys.interpolate("slerp").joint_positions()
    for suffix in (".bvh", ".csv", ".x3d", ".wrl", ".glb", ".gltf"):
        out = tmp_path / f"out{suffix}"
        assert main(["export", str(src), "--to", str(out)]) == 0, suffix
        assert out.stat().st_size > 0
    _, motion = bvh.load(tmp_path / "out.bvh")
    np.testing.assert_allclose(motion.joint_positions(), expected, atol=1e-5)
    np.testing.assert_allclose(load_csv(tmp_path / "out.csv", sk).joint_positions(), expected, atol=1e-9)
    back = hanim.load_x3d(tmp_path / "out.x3d")
    assert back.frames == keys.frames
    assert (tmp_path / "out.glb").read_bytes()[:4] == b"glTF"
    assert "done:" in capsys.readouterr().err


def test_export_command_refuses_unknown_formats(tmp_path, capsys):
    assert main(["export", str(tmp_path / "k.humocap.json"), "--to", str(tmp_path / "x.fbx")]) == 2
    assert "unknown output type .fbx" in capsys.readouterr().err


def test_import_command_turns_a_cmu_clip_into_humanoid_keys(tmp_path, shared_data, capsys):
    out = tmp_path / "walk.humocap.json"
    assert main(["import", str(shared_data / "bvh" / "cmu_131_01_walk.bvh"), "--every", "18",
                 "--to", str(out)]) == 0
    keys = KeyframeSet.load(out)
    assert keys.skeleton.joint_names == Skeleton.humanoid().joint_names
    assert keys.frames[:3] == [0, 18, 36] and keys.frames[-1] == 993 and keys.fps == 120
    assert "done:" in capsys.readouterr().err


def test_import_never_writes_over_its_input_or_existing_keys(tmp_path, shared_data, capsys):
    # before: `humocap import X --to X` replaced the BVH with JSON and exited 0
    clip = tmp_path / "walk.bvh"
    clip.write_bytes((shared_data / "bvh" / "cmu_131_01_walk.bvh").read_bytes())
    before = clip.read_bytes()
    assert main(["import", str(clip), "--to", str(clip)]) == 2
    assert "is the input file" in capsys.readouterr().err and clip.read_bytes() == before
    # an existing key file (hand-posed keys) is kept unless --force
    keys_path = tmp_path / "mine.humocap.json"
    sk = Skeleton.humanoid()
    mine = KeyframeSet(sk, 25, 50)
    mine.set(7, Pose.rest(sk).with_joint(sk, "l_elbow", [-40, 0, 0], degrees=True))
    mine.save(keys_path)
    saved = keys_path.read_bytes()
    for extra in ([], ["--keep-skeleton"]):
        assert main(["import", str(clip), "--to", str(keys_path), *extra]) == 2
        assert "already exists; pass --force" in capsys.readouterr().err
        assert keys_path.read_bytes() == saved
    assert main(["import", str(clip), "--to", str(keys_path), "--every", "200", "--force"]) == 0
    assert KeyframeSet.load(keys_path).frames[:2] == [0, 200]


def test_export_never_writes_over_its_input(tmp_path, capsys):
    sk = Skeleton.humanoid()
    keys = KeyframeSet(sk, 25, 10)
    keys.set(0, Pose.rest(sk))
    src = tmp_path / "k.humocap.json"
    keys.save(src)
    link = tmp_path / "same.json"
    link.symlink_to(src)
    assert main(["export", str(src), "--to", str(link)]) == 2
    assert "is the input file" in capsys.readouterr().err
    assert KeyframeSet.load(src).frames == [0]


def test_cli_reports_file_system_errors_without_a_traceback(tmp_path, capsys):
    folder = tmp_path / "keys.humocap.json"
    folder.mkdir()
    assert main(["check", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("humocap: error:") and "keys.humocap.json" in err and "Traceback" not in err
