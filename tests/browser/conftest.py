"""Fixtures for the real-browser tests: a JupyterLab server, Debian's Chromium, a page.

These tests run in the normal suite. They never skip: without Chromium or Playwright they
fail and say what to install. Select or deselect them with ``-m browser`` / ``-m "not
browser"``.

On a failing test the page fixture saves a screenshot and prints the browser's console,
the notebook's state and the tail of the server log (kernel stderr included).
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest

from . import harness

HERE = Path(__file__).resolve().parent

_METRICS = pytest.StashKey[list]()


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "browser: end-to-end test in a real browser (JupyterLab + headless Debian Chromium via "
        "Playwright); needs `apt-get install chromium` and `pip install playwright`")
    config.stash[_METRICS] = []


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    report = yield
    setattr(item, f"rep_{report.when}", report)  # the page fixture looks at rep_call
    return report


def pytest_terminal_summary(terminalreporter, exitstatus, config: pytest.Config) -> None:
    lines = config.stash.get(_METRICS, [])
    if lines:
        terminalreporter.section("browser timings")
        for line in lines:
            terminalreporter.write_line(line)


@pytest.fixture
def browser_metrics(request: pytest.FixtureRequest):
    """``browser_metrics("text")`` adds a line to the 'browser timings' section of the summary."""
    lines = request.config.stash[_METRICS]
    return lambda text: lines.append(f"{request.node.name}: {text}")


@pytest.fixture(scope="session")
def playwright():
    """Playwright's sync API, started once (its Node driver ships in the PyPI wheel)."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.fail("the browser tests need Playwright from PyPI: `.venv/bin/pip install playwright` "
                    "(it is in the `test` extra). Do not run `playwright install`: the tests use "
                    "Debian's Chromium.", pytrace=False)
    if not (os.path.isfile(harness.CHROMIUM) and os.access(harness.CHROMIUM, os.X_OK)):
        pytest.fail(f"the browser tests need Chromium at {harness.CHROMIUM}: "
                    "`apt-get update && apt-get install -y chromium` (scripts/setup.sh --test does it)",
                    pytrace=False)
    with sync_playwright() as p:
        yield p


@pytest.fixture(scope="module")
def start_jupyterlab(tmp_path_factory: pytest.TempPathFactory):
    """``start_jupyterlab(*notebooks)``: a server whose root holds copies of the notebooks.

    Every server started through it is stopped (kernels included) when the module is done,
    whether its tests passed or not.
    """
    servers: list[harness.JupyterLab] = []

    def start(*notebooks: Path, settings: dict | None = None) -> harness.JupyterLab:
        work = tmp_path_factory.mktemp("jupyterlab")
        root = work / "root"
        root.mkdir()
        for nb in notebooks:
            harness.copy_notebook(Path(nb), root)
        lab = harness.JupyterLab.start(root, work / "lab", settings=settings)
        servers.append(lab)
        return lab

    yield start
    for lab in servers:
        lab.stop()


@pytest.fixture(scope="module", params=harness.COMMS_SETTINGS, ids=lambda v: f"comms={v}")
def comms(request: pytest.FixtureRequest) -> str:
    """JupyterLab's ``commsOverSubshells`` for this run: every browser test runs once with
    each value of :data:`harness.COMMS_SETTINGS` (set explicitly, never JupyterLab's default)."""
    return request.param


@pytest.fixture(scope="module")
def lab_for(start_jupyterlab, comms: str):
    """``lab_for(*notebooks)``: a server with ``commsOverSubshells`` set to :func:`comms`'s
    value, stopped when the tests of this value are done (so that two servers and their
    kernels never run at once)."""
    started: list[harness.JupyterLab] = []

    def start(*notebooks: Path) -> harness.JupyterLab:
        lab = start_jupyterlab(*notebooks, settings=harness.comms_settings(comms))
        started.append(lab)
        return lab

    yield start
    for lab in started:
        lab.stop()


@pytest.fixture
def browser_context(playwright, tmp_path: Path):
    """A headless Chromium with a brand-new profile; closed (process ended) afterwards."""
    context = harness.launch_chromium(playwright, tmp_path / "chromium-profile")
    yield context
    try:
        context.close()
    finally:
        shutil.rmtree(tmp_path / "chromium-profile", ignore_errors=True)


@pytest.fixture
def page(browser_context, request: pytest.FixtureRequest, tmp_path: Path):
    """An instrumented page (see :func:`harness.new_page`); on failure, leaves evidence."""
    pg = harness.new_page(browser_context)
    yield pg
    report = getattr(request.node, "rep_call", None)
    if report is not None and report.failed:
        shot = tmp_path / "failure.png"
        try:
            pg.screenshot(path=str(shot), full_page=True, timeout=10_000)
            print(f"\nscreenshot of the page at the failure: {shot}")
        except Exception as err:  # the browser may be the thing that broke
            print(f"\n(no screenshot: {err})")
        print(pg.humocap_log.summary())
        with_lab = [v for v in request.node.funcargs.values() if isinstance(v, harness.JupyterLab)]
        for lab in with_lab:
            try:
                print("notebook:", harness.notebook_state(pg))
            except Exception:
                pass
            print(f"--- {lab.log_path} (tail) ---\n{lab.log_tail(80)}")


@pytest.fixture
def stopwatch():
    """Seconds since the test started (monotonic)."""
    t0 = time.monotonic()
    return lambda: time.monotonic() - t0
