"""humocap.doctor: each check finds what it should, and says how to fix it when it is wrong."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from humocap import doctor


def by_name(results, name):
    (found,) = [c for c in results if c.name == name]
    return found


def test_checks_cover_everything_the_report_promises():
    results = doctor.checks(gl=False)
    names = [c.name for c in results]
    for name in ["python", "humocap", "numpy", "scipy", "opencv", "av", "pyvista", "vtk", "trame",
                 "jupyterlab", "ipywidgets", "anywidget", "commsOverSubshells"]:
        assert name in names
    assert any(n.startswith("disk (") for n in names)
    assert all(c.status in doctor.STATUSES for c in results)
    assert by_name(results, "python").value.startswith(".".join(map(str, sys.version_info[:3])))
    import numpy
    assert by_name(results, "numpy").value.split()[0] == numpy.__version__
    # every problem says what to do
    assert all(c.hint for c in results if c.status in ("warn", "fail"))


def test_off_screen_gl_works_here():
    check = doctor.gl_check(timeout=180)
    assert check.status == "ok", check
    assert check.value and "RenderWindow" in check.value


def test_a_broken_gl_environment_fails_with_a_hint(monkeypatch):
    # libglvnd finds no EGL vendor: VTK cannot make a context (seen: it crashes the process)
    monkeypatch.setenv("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent/egl_vendor.json")
    check = doctor.gl_check(timeout=180)
    assert check.status == "fail", check
    assert "a test render failed" in check.value
    assert "libegl1" in check.hint and "__EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent/egl_vendor.json" in check.hint


def test_a_gl_probe_that_does_not_finish_in_time_fails():
    check = doctor.gl_check(timeout=0.01)
    assert check.status == "fail"
    assert "did not finish within 0.01 s" in check.value and "hangs" in check.hint


def _schema_default() -> str:
    """commsOverSubshells' default, read from JupyterLab's own schema file."""
    from jupyterlab.commands import get_app_dir
    path = Path(get_app_dir()) / "schemas" / "@jupyterlab" / "apputils-extension" / "kernels-settings.json"
    return json.loads(path.read_text())["properties"]["commsOverSubshells"]["default"]


def test_comms_setting_default(monkeypatch, tmp_path):
    monkeypatch.setenv("JUPYTERLAB_SETTINGS_DIR", str(tmp_path / "empty"))
    check = doctor.comms_check()
    assert check.value == f"{_schema_default()!r} from JupyterLab's default (or an overrides.json)"
    assert check.status == "info" and "works either way" in check.hint


@pytest.mark.parametrize("value", ["disabled", "perCommTarget"])
def test_comms_setting_from_user_settings(monkeypatch, tmp_path, value):
    settings = tmp_path / "user-settings"
    path = settings / "@jupyterlab" / "apputils-extension" / "kernels-settings.jupyterlab-settings"
    path.parent.mkdir(parents=True)
    json5 = "{\n  // as the Settings Editor writes it (JSON5)\n  " + f'"commsOverSubshells": "{value}"' + "\n}\n"
    path.write_text(json5)
    monkeypatch.setenv("JUPYTERLAB_SETTINGS_DIR", str(settings))
    check = doctor.comms_check()
    assert check.value == f"{value!r} from user settings in {settings}"
    thread = "main thread" if value == "disabled" else "subshell thread"
    assert thread in check.hint


def test_disk_space(tmp_path, monkeypatch):
    (ok,) = doctor.disk_checks([("here", tmp_path)])
    free = shutil.disk_usage(tmp_path).free / 2**30
    shown = float(ok.value.split()[0])
    assert abs(shown - free) < 0.2 and str(tmp_path) in ok.value
    monkeypatch.setattr(doctor, "DISK_FAIL", 2**60)
    (low,) = doctor.disk_checks([("here", tmp_path / "not" / "made" / "yet")])
    assert low.status == "fail" and "free some space" in low.hint


def test_versions_outside_the_bounds_or_conflicting(monkeypatch):
    real = doctor._version
    fake = {"numpy": "3.0.0", "opencv-python": "4.9.0.80", "scipy": None}
    monkeypatch.setattr(doctor, "_version", lambda d: fake[d] if d in fake else real(d))
    monkeypatch.setattr(doctor, "_declared_bounds", lambda: {"numpy": ">=1.24,<3"})
    results = doctor.version_checks()
    numpy = by_name(results, "numpy")
    assert numpy.status == "warn" and "outside humocap's bounds numpy>=1.24,<3" in numpy.hint
    scipy = by_name(results, "scipy")
    assert (scipy.status, scipy.value) == ("fail", "not installed") and "pip install scipy" in scipy.hint
    if real("opencv-contrib-python-headless"):
        opencv = by_name(results, "opencv")
        assert opencv.status == "fail" and "pip uninstall opencv-python" in opencv.hint


def test_main_exit_code_and_json(capsys, monkeypatch):
    monkeypatch.setattr(doctor, "checks", lambda gl_timeout=60.0: [
        doctor.Check("a", "ok", "1"), doctor.Check("b", "fail", "2", "do this")])
    assert doctor.main([]) == 1
    out = capsys.readouterr().out
    assert "FAIL" in out and "fix: do this" in out
    monkeypatch.setattr(doctor, "checks", lambda gl_timeout=60.0: [doctor.Check("a", "ok", "1")])
    assert doctor.main(["--json"]) == 0
    assert json.loads(capsys.readouterr().out) == [{"name": "a", "status": "ok", "value": "1", "hint": ""}]


def test_versions_line_from_the_command_line():
    proc = subprocess.run([sys.executable, "-m", "humocap.doctor", "--versions"], capture_output=True,
                          text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    import numpy
    assert f"numpy {numpy.__version__}" in proc.stdout and proc.stdout.startswith("python ")
