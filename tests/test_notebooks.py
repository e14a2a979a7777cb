"""The notebooks run headless, top to bottom, and print the numbers they teach."""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def run_notebook(name: str) -> str:
    """Execute a notebook in a fresh kernel; return everything it printed."""
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
    text = []
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream" and out.get("name") == "stdout":
                text.append(out["text"])
    return "".join(text)


@pytest.fixture(scope="module")
def quickstart() -> str:
    return run_notebook("00_quickstart.ipynb")


@pytest.fixture(scope="module")
def posing() -> str:
    return run_notebook("01_pose_a_video.ipynb")


def test_every_notebook_is_tested():
    tested = {"00_quickstart.ipynb", "01_pose_a_video.ipynb", "02_interpolation_methods.ipynb",
              "03_keyframe_study.ipynb"}
    assert {p.name for p in NOTEBOOKS.glob("*.ipynb")} <= tested


def test_quickstart_builds_the_humanoid_and_round_trips_its_keys(quickstart):
    assert "Skeleton(16 joints, height 1.750 m)" in quickstart
    assert "keys at frames [0, 48]" in quickstart
    assert "warnings: none" in quickstart
    assert "reopened 2 keys; identical: True" in quickstart


def test_quickstart_shows_nlerp_behind_slerp_at_a_quarter(quickstart):
    turned = dict(re.findall(r"(\w+): elbow at frame 12 \(t = 1/4\) has turned ([\d.]+) deg", quickstart))
    assert set(turned) == {"euler", "axis_angle", "nlerp", "slerp", "spline"}
    assert turned["slerp"] == "22.500"
    assert turned["nlerp"] == "21.598"


def test_posing_notebook_poses_saves_reopens_replays_and_exports(posing):
    assert "demo clip: 120 frames, 640x360 px, 25 fps" in posing
    keys = "[0, 8, 16, 24, 32, 40, 48, 56, 64, 72, 80, 88, 96, 104, 112, 119]"
    assert f"keys at frames {keys}" in posing
    errors = {m: (float(mean), float(mx)) for m, mean, mx in re.findall(
        r"(\w+): joint position error mean ([\d.]+) mm, max ([\d.]+) mm", posing)}
    assert set(errors) == {"slerp", "euler", "spline"}
    assert errors["slerp"][0] < 20.0            # sixteen keys recover the walk to 1–2 cm on average
    assert errors["spline"][1] < errors["slerp"][1]   # the C¹ curve follows the swing foot better
    assert f"reopened at frame 45 with keys {keys}" in posing
    assert "same keys: True" in posing
    assert re.search(r"wrote demo_overlay.mp4 \(\d+ KiB\)", posing)


def test_posing_notebook_suggests_key_frames_on_the_real_clip(posing, shared_data):
    """Video key suggestions on the OpenPose street clip, shown with thumbnails."""
    found = re.findall(r"key candidate: frame +(\d+) +(\w+)", posing)
    frames = [int(f) for f, _ in found]
    kinds = {k for _, k in found}
    assert frames[0] == 0 and frames[-1] == 204 and frames == sorted(set(frames))   # the 205-frame clip
    assert 3 <= len(frames) <= 30
    assert {"camera_start", "camera_stop"} <= kinds
    listed = re.search(r"go to: \[(.*)\] \.\.\.", posing).group(1)    # the editor's jump list
    assert re.findall(r"◆ +(\d+) ·", listed) == [str(f) for f in frames[:4]]
