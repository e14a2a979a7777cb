"""Static checks: ruff on the whole repository, mypy on the math modules.

The rules live in pyproject.toml (``[tool.ruff]``, ``[tool.mypy]``); ruff and mypy are in the
``test`` extra and its lock. Both run as subprocesses of this interpreter, from the
repository's root, so the result is the same as ``python -m ruff check .`` and
``python -m mypy`` typed there.

The repository as a whole does not pass yet: those two tests are marked ``xfail(strict=True)``
with what is left, so they run every time, and the day the code is clean they XPASS, which
fails the run until the mark is removed. The files listed in ``CLEAN`` must pass already.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: Files that pass ruff today and must keep passing (more join as the lead cleans up).
CLEAN = ["humocap/doctor.py", "tests/conftest.py", "tests/browser", "tests/test_doctor.py", "tests/test_lint.py"]


def run_tool(*argv: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m <tool> ...`` in the repository's root; fails (never skips) if the tool is missing."""
    proc = subprocess.run([sys.executable, "-m", *argv], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout, check=False)
    if "No module named" in proc.stderr and argv[0] in proc.stderr:
        pytest.fail(f"{argv[0]} is not installed in {sys.executable}: it is in the test extra "
                    "(bash scripts/setup.sh --test)", pytrace=False)
    return proc


def report(proc: subprocess.CompletedProcess, what: str) -> str:
    text = (proc.stdout + proc.stderr).strip()
    lines = text.splitlines()
    shown = "\n".join(lines[-80:])
    return f"{what} found problems (exit {proc.returncode}; last {min(len(lines), 80)} lines):\n{shown}"


def test_ruff_clean_files():
    proc = run_tool("ruff", "check", "--no-cache", "--output-format", "concise", *CLEAN)
    assert proc.returncode == 0, report(proc, "ruff on " + " ".join(CLEAN))


@pytest.mark.xfail(strict=True, reason="the code has 52 ruff findings left (see the env helper's report): "
                   "19 I001, 9 UP037, 5 E501, 5 B007, 4 UP035, 3 UP017, 3 UP033, 2 E731, 2 F401, 1 E741")
def test_ruff_whole_repository():
    proc = run_tool("ruff", "check", "--no-cache", "--output-format", "concise", "--statistics", ".")
    assert proc.returncode == 0, report(proc, "ruff check .")


@pytest.mark.xfail(strict=True, reason="the math modules have 42 mypy errors left (see the env helper's "
                   "report): 17 arg-type, 6 unused-ignore, 4 index, 3 var-annotated, 3 operator, 3 assignment, "
                   "2 misc, 2 call-overload, 1 return-value, 1 attr-defined")
def test_mypy_math_modules():
    proc = run_tool("mypy", "--no-incremental", "--cache-dir", "/dev/null")
    assert proc.returncode == 0, report(proc, "mypy (files from [tool.mypy] in pyproject.toml)")


def test_the_checks_can_fail(tmp_path):
    """The tools really run with the repository's rules: a file with an unused import and a
    wrongly typed call fails both."""
    bad = tmp_path / "bad.py"
    bad.write_text("import os\n\n\ndef f(x: int) -> int:\n    return x\n\n\nf('a')\n")
    proc = run_tool("ruff", "check", "--no-cache", "--config", str(REPO / "pyproject.toml"), str(bad))
    assert proc.returncode == 1 and "F401" in proc.stdout, proc.stdout + proc.stderr
    proc = run_tool("mypy", "--no-incremental", "--cache-dir", "/dev/null", "--config-file",
                    str(REPO / "pyproject.toml"), str(bad))
    assert proc.returncode == 1 and "arg-type" in proc.stdout, proc.stdout + proc.stderr


def _requirements(extra: str, project: dict) -> list[str]:
    """The requirements of ``humocap[extra]``, with the extras it names expanded."""
    out = []
    for req in project["optional-dependencies"][extra]:
        if req.startswith("humocap["):
            for sub in req[len("humocap["):-1].split(","):
                out += _requirements(sub.strip(), project)
        else:
            out.append(req)
    return out


@pytest.mark.parametrize("lock_kind, extra", [("app", "all"), ("test", "test")])
def test_locks_keep_to_pyproject_bounds(lock_kind, extra):
    """Every lock pins each direct dependency of its extra, within pyproject.toml's bounds
    (a lock edited by hand, or bounds changed without re-locking, fails here)."""
    import re
    import tomllib

    from packaging.requirements import Requirement

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    wanted = [Requirement(r) for r in project["dependencies"] + _requirements(extra, project)]
    locks = sorted((REPO / "requirements").glob(f"{lock_kind}-py3.*.lock"))
    assert locks, f"no requirements/{lock_kind}-py3.*.lock: run scripts/update-lock.sh"
    norm = lambda name: re.sub(r"[-_.]+", "-", name).lower()  # noqa: E731
    for lock in locks:
        pins = {norm(m[1]): m[2] for m in re.finditer(r"^([A-Za-z0-9._-]+)==(\S+)", lock.read_text(), re.M)}
        for req in wanted:
            assert norm(req.name) in pins, f"{lock.name} does not pin {req.name}"
            assert req.specifier.contains(pins[norm(req.name)], prereleases=True), (
                f"{lock.name} pins {req.name}=={pins[norm(req.name)]}, outside pyproject.toml's {req}")
