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
    from humocap.rotations import (  # noqa: F401
        euler_from_quat,
        quat_angle,
        quat_apply,
        quat_from_axis_angle,
        quat_from_euler,
        quat_multiply,
    )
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


def _environment_without_the_notebook_extra(root: Path) -> Path:
    """A real virtual environment with humocap and its [video] extra only (numpy, scipy,
    OpenCV, PyAV: links to this environment's copies), and none of the notebook packages."""
    import importlib.metadata as md
    import os
    import sysconfig
    import venv
    venv.create(root, with_pip=False)
    python = root / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    ours = Path(sysconfig.get_paths()["purelib"])
    for dist in ("numpy", "scipy", "opencv-contrib-python-headless", "av"):
        tops = {Path(str(f)).parts[0] for f in md.distribution(dist).files or []}
        for top in tops:
            if (ours / top).exists() and not (site / top).exists() and not top.endswith(".pth"):
                os.symlink(ours / top, site / top)
    (site / "humocap-checkout.pth").write_text(str(Path(humocap.__file__).resolve().parents[1]) + "\n")
    return python


def test_render_command_makes_an_overlay_video_without_the_notebook_extra(tmp_path):
    from humocap.video import VideoSource, write_video
    python = _environment_without_the_notebook_extra(tmp_path / "env")
    for module in ("ipywidgets", "matplotlib", "pyvista", "trame", "anywidget", "IPython"):
        probe = subprocess.run([str(python), "-c", f"import {module}"], capture_output=True, text=True)
        assert probe.returncode != 0 and "ModuleNotFoundError" in probe.stderr, module
    clip = tmp_path / "clip.mp4"
    write_video(clip, [np.full((180, 320, 3), 30 + 5 * i, np.uint8) for i in range(24)], fps=12)
    sk = Skeleton.humanoid()
    keys = KeyframeSet(sk, 12, 24)
    keys.set(0, Pose.rest(sk))
    keys.set(20, Pose.rest(sk).with_joint(sk, "l_elbow", [-90, 0, 0], degrees=True))
    keys.save(tmp_path / "k.humocap.json")
    out = tmp_path / "overlay.mp4"
    run = subprocess.run([str(python), "-m", "humocap.cli", "render", str(tmp_path / "k.humocap.json"), str(clip),
                          "--to", str(out)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "done:" in run.stderr
    with VideoSource(out) as v:
        assert len(v) == 24 and v.size == (320, 180)
        # the stick figure is drawn: the frame differs from the flat input
        assert np.abs(v.frame(5).astype(int) - (30 + 25)).max() > 60
    # an existing input is never the output
    again = subprocess.run([str(python), "-m", "humocap.cli", "render", str(tmp_path / "k.humocap.json"),
                            str(clip), "--to", str(clip)], capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "is the input file" in again.stderr


def test_export_of_a_bvh_clip_writes_every_format(tmp_path, shared_data, capsys):
    # before: `humocap export CLIP.bvh --to OUT.glb` always failed ("applies to a KeyframeSet only")
    from humocap.io import bvh
    clip = shared_data / "bvh" / "cmu_131_01_walk.bvh"
    _, motion = bvh.load(clip)
    for suffix in (".glb", ".gltf", ".bvh", ".csv", ".x3d", ".wrl"):
        out = tmp_path / f"walk{suffix}"
        assert main(["export", str(clip), "--to", str(out)]) == 0, (suffix, capsys.readouterr().err)
        assert out.stat().st_size > 1000
    assert (tmp_path / "walk.glb").read_bytes()[:4] == b"glTF"
    _, back = bvh.load(tmp_path / "walk.bvh")
    np.testing.assert_allclose(back.joint_positions(), motion.joint_positions(), atol=1e-4)


def test_a_closed_pipe_ends_the_command_quietly(monkeypatch, capsys):
    # `humocap check K | head`: a BrokenPipeError (an OSError) is not an error to report
    import humocap.cli as cli

    def closed(args):
        raise BrokenPipeError(32, "Broken pipe")
    monkeypatch.setattr(cli, "cmd_check", closed)
    assert cli.main(["check", "anything.humocap.json"]) == 0
    assert "error" not in capsys.readouterr().err
