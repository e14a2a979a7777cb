"""Real-browser harness: JupyterLab in a subprocess, Debian's Chromium driven by Playwright.

What it gives a test (see ``test_browser_smoke.py`` for all of it in use)::

    lab = JupyterLab.start(root_dir, work_dir)          # 127.0.0.1, free port, random token
    context = launch_chromium(playwright, profile_dir)  # /usr/bin/chromium, headless, offline
    page = new_page(context)                            # instrumented: key presses, image loads
    open_notebook(page, lab, "smoke.ipynb")
    run_all_cells(page)                                 # 'notebook:run-all-cells', waits for the end
    handle = slider_handle(slider(page, "angle"))
    t0 = press_slider_key(page, handle, "ArrowRight")
    change = wait_image_change(page, image(page), previous_src, timeout=10)
    change.src, change.load_ms                          # key press -> <img> load event, in ms
    reload_and_reopen(page, lab, "smoke.ipynb")
    lab.stop()

Nothing here downloads anything: the browser is the system's (``apt-get install chromium``),
Playwright is the PyPI wheel (``pip install playwright``; ``playwright install`` is never run),
and Chromium is started with the flags that keep it off the network.

Every wait has a timeout and raises :class:`HarnessError` with what it saw (cell prompts,
kernel status, error outputs) so that a failure in CI says what went wrong.

Why JupyterLab, not nbclient: where a widget callback (``observe``, ``on_click``) runs
depends on the front end. JupyterLab's setting ``commsOverSubshells`` (plugin
``@jupyterlab/apputils-extension:kernels-settings``) decides it with ipykernel 7:

* ``"disabled"`` (JupyterLab 4.7's default): comm messages go to the main shell, so callbacks
  run on the kernel's main thread, one at a time, and wait while a cell runs;
* ``"perCommTarget"`` (4.6's default) or ``"perComm"``: they go to a kernel *subshell*, so
  callbacks run on a subshell thread, alongside a running cell -- or on the main thread:
  ipykernel 7 routes a comm's next message to the loop that last sent on that comm, so e.g.
  the first slider move after the cell ran is handled on the main thread and the following
  ones on the subshell, and a button whose callback sends nothing stays on the main thread.

Only a real front end exercises that. The tests never rely on JupyterLab's default: they set
the value explicitly (:func:`comms_settings`, :data:`COMMS_SETTINGS`) and run both ways, and
:func:`comms_over_subshells` reads back what the page actually uses.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

CHROMIUM = os.environ.get("HUMOCAP_CHROMIUM", "/usr/bin/chromium")

#: Flags for Debian's Chromium under Playwright (headless is Playwright's own option).
#: --no-sandbox: we run as root (CI too), where Chromium's sandbox refuses to start.
#: --disable-gpu: no GPU, no display. The rest keep the browser from phoning home (Google
#: services, component and variation updates, sync, QUIC probes), which on a closed network
#: is a flood of failing connections. The profile is a fresh --user-data-dir per run, given
#: through ``launch_persistent_context`` (Playwright refuses --user-data-dir in ``args``).
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-proxy-server",  # never route the loopback traffic through a proxy from the environment
    # Even so, Chromium 156 still tries content-autofill.googleapis.com (JupyterLab has
    # forms), accounts.google.com/ListAccounts and update.googleapis.com. This makes every
    # host name but ours unresolvable inside the browser: no DNS query, no connection, the
    # attempt fails at once. (IP literals are mapped too, hence EXCLUDE 127.0.0.1.)
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1, EXCLUDE localhost",
]

#: JupyterLab user settings written for every run (the real defaults otherwise): no
#: news/update toast (it would also ask to go online), no extension manager, no autosave (a
#: reload must find the notebook exactly as it was on disk). ``commsOverSubshells`` is set
#: by each test through :func:`comms_settings`.
LAB_SETTINGS: dict[str, dict[str, Any]] = {
    "@jupyterlab/apputils-extension/notification": {"fetchNews": "false", "checkForUpdates": False},
    "@jupyterlab/extensionmanager-extension/plugin": {"enabled": False},
    "@jupyterlab/docmanager-extension/plugin": {"autosave": False},
}

#: The plugin that holds ``commsOverSubshells`` (its settings file: ``<id with / for :>.jupyterlab-settings``).
KERNELS_PLUGIN = "@jupyterlab/apputils-extension:kernels-settings"

#: The values of ``commsOverSubshells`` every browser test runs with: off (JupyterLab 4.7's
#: default: callbacks on the kernel's main thread) and on (4.6's default: on a subshell thread).
COMMS_SETTINGS = ("disabled", "perCommTarget")


def comms_settings(value: str) -> dict[str, dict[str, Any]]:
    """The ``settings`` for :meth:`JupyterLab.start` that set ``commsOverSubshells`` to ``value``."""
    if value not in ("disabled", "perComm", "perCommTarget"):
        raise ValueError(f"commsOverSubshells: expected 'disabled', 'perComm' or 'perCommTarget', not {value!r}")
    return {KERNELS_PLUGIN.replace(":", "/"): {"commsOverSubshells": value}}


#: Installed in every page before JupyterLab's own scripts (``add_init_script``): it records
#: each keydown and each <img> load with performance.now(), and hashes blob: images (the way
#: ipywidgets.Image shows its bytes) before ipywidgets revokes their URL on the next update.
INSTRUMENT_JS = r"""
(() => {
  if (window.__humocap) return;
  const h = window.__humocap = {keys: [], loads: [], keepBytes: false};
  const hex = buf => Array.from(new Uint8Array(buf), b => b.toString(16).padStart(2, '0')).join('');
  const b64 = buf => { let s = ''; const u = new Uint8Array(buf);
    for (let i = 0; i < u.length; i += 0x8000) s += String.fromCharCode.apply(null, u.subarray(i, i + 0x8000));
    return btoa(s); };
  document.addEventListener('keydown', e => {
    h.keys.push({key: e.key, t: performance.now()});
  }, true);
  // load does not bubble, but it does pass the capture phase of the document.
  document.addEventListener('load', e => {
    const el = e.target;
    if (!(el instanceof HTMLImageElement)) return;
    const rec = {src: el.src, t_load: performance.now(), t_decoded: null, sha256: null,
                 size: null, b64: null, error: null};
    h.loads.push(rec);
    if (h.loads.length > 500) h.loads.splice(0, h.loads.length - 500);
    el.decode().then(() => { rec.t_decoded = performance.now(); },
                     err => { rec.t_decoded = -1; rec.error = String(err); });
    if (el.src.startsWith('blob:')) {
      fetch(el.src).then(r => r.arrayBuffer()).then(async buf => {
        rec.size = buf.byteLength;
        if (h.keepBytes) rec.b64 = b64(buf);
        rec.sha256 = hex(await crypto.subtle.digest('SHA-256', buf));
      }).catch(err => { rec.sha256 = 'unavailable'; rec.error = String(err); });
    }
  }, true);
  // Pointer events that reach this document (a drag on the 3D view's canvas, in its iframe).
  h.pointers = {pointerdown: 0, pointermove: 0, pointerup: 0};
  for (const type of Object.keys(h.pointers))
    document.addEventListener(type, () => { h.pointers[type]++; }, true);
  // WebGL canvases: count the frames drawn (vtk.js draws with drawArrays/drawElements and
  // shows the result at the next animation frame): gl_frames() in the harness reads it.
  const getContext = HTMLCanvasElement.prototype.getContext;
  HTMLCanvasElement.prototype.getContext = function (type, ...rest) {
    const ctx = getContext.call(this, type, ...rest);
    if (ctx && /webgl/.test(String(type)) && !ctx.__humocapCounted) {
      ctx.__humocapCounted = true;
      const gl = this.__humocapGL = {draws: 0, frames: 0, last: null, pending: false};
      for (const name of ['drawArrays', 'drawElements', 'drawArraysInstanced', 'drawElementsInstanced',
                          'drawRangeElements']) {
        const fn = ctx[name];
        if (typeof fn !== 'function') continue;
        ctx[name] = function (...args) {
          gl.draws++;
          if (!gl.pending) {
            gl.pending = true;
            requestAnimationFrame(() => { gl.pending = false; gl.frames++; gl.last = performance.now(); });
          }
          return fn.apply(this, args);
        };
      }
    }
    return ctx;
  };
})();
"""


class HarnessError(AssertionError):
    """A wait ran out or the page is not in the state the test needs (message says which)."""


# --------------------------------------------------------------------------- JupyterLab


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: Loopback requests from the test process must not go to a proxy named in the environment.
_OPENER = urllib.request.build_opener(urllib.request.ProxyHandler({}))


@dataclass
class JupyterLab:
    """A JupyterLab server on 127.0.0.1 serving ``root_dir``, for one test session.

    Everything it writes (config, runtime files, settings, workspaces, IPython profile, its
    log) goes under ``work_dir``, so the user's own Jupyter setup never leaks in and CI and a
    developer's machine run the same thing. The kernel runs in the notebook's folder.
    """

    root_dir: Path
    work_dir: Path
    port: int
    token: str
    process: subprocess.Popen
    log_path: Path
    argv: list[str] = field(default_factory=list)
    #: the user settings written for it (plugin path -> values)
    settings: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def comms(self) -> str | None:
        """The ``commsOverSubshells`` value written for this server (None: JupyterLab's default)."""
        return self.settings.get(KERNELS_PLUGIN.replace(":", "/"), {}).get("commsOverSubshells")

    @property
    def url(self) -> str:
        """Base URL, e.g. ``http://127.0.0.1:43117`` (no trailing slash, no token)."""
        return f"http://127.0.0.1:{self.port}"

    def lab_url(self, path: str = "") -> str:
        """The URL that opens JupyterLab (on ``path``, if given) and logs the browser in."""
        tree = f"/tree/{path}" if path else ""
        return f"{self.url}/lab{tree}?token={self.token}"

    @staticmethod
    def command(root_dir: Path, work_dir: Path, port: int, token: str) -> list[str]:
        """The server's argv.

        ``-m jupyterlab`` with this interpreter (the venv's; the kernel is the venv's too);
        ``--no-browser``; ``ip=127.0.0.1`` and a port we picked (``port_retries=0``: fail
        rather than silently move to another port); a random token (``IdentityProvider``,
        jupyter_server 2); the temporary ``root_dir``; ``allow_root`` (CI runs as root and
        the server refuses to start as root without it); no terminals (not needed).
        ``expose_app_in_browser`` sets ``window.jupyterapp`` (JupyterLab's command registry,
        shell, sessions: the robust handle on "run all cells" and kernel status).
        No outbound requests: ``news_url=None`` and ``NeverCheckForUpdate`` (announcements,
        update check), ``extension_manager=readonly`` (the default "pypi" manager queries
        the package index). User settings and workspaces go to our own folders, not ~/.jupyter.
        """
        return [
            sys.executable, "-m", "jupyterlab",
            "--no-browser",
            "--ServerApp.ip=127.0.0.1",
            f"--ServerApp.port={port}",
            "--ServerApp.port_retries=0",
            f"--IdentityProvider.token={token}",
            f"--ServerApp.root_dir={root_dir}",
            "--ServerApp.allow_root=True",
            "--ServerApp.terminals_enabled=False",
            "--LabApp.expose_app_in_browser=True",
            "--LabApp.news_url=None",
            "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
            "--LabApp.extension_manager=readonly",
            f"--LabApp.user_settings_dir={work_dir / 'lab-settings'}",
            f"--LabApp.workspaces_dir={work_dir / 'lab-workspaces'}",
        ]

    @classmethod
    def start(cls, root_dir: Path, work_dir: Path, timeout: float = 90.0,
              settings: dict[str, dict[str, Any]] | None = None) -> JupyterLab:
        """Start the server and return once ``/api/status`` answers.

        ``settings`` is merged over :data:`LAB_SETTINGS` (plugin id, with ``/`` for ``:``
        -> user settings), e.g. :func:`comms_settings` ``("disabled")``.
        """
        root_dir, work_dir = Path(root_dir).resolve(), Path(work_dir).resolve()
        all_settings = {**LAB_SETTINGS, **(settings or {})}
        for plugin, values in all_settings.items():
            path = work_dir / "lab-settings" / f"{plugin}.jupyterlab-settings"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(values))
        env = dict(os.environ)
        for var, sub in [("JUPYTER_CONFIG_DIR", "config"), ("JUPYTER_DATA_DIR", "data"),
                         ("JUPYTER_RUNTIME_DIR", "runtime"), ("IPYTHONDIR", "ipython")]:
            env[var] = str(work_dir / sub)
            (work_dir / sub).mkdir(parents=True, exist_ok=True)
        env.pop("JUPYTER_PATH", None)
        env.pop("JUPYTERLAB_DIR", None)
        env["PYDEVD_DISABLE_FILE_VALIDATION"] = "1"  # debugpy's frozen-modules warning
        env["JUPYTER_PLATFORM_DIRS"] = "1"

        last_error = ""
        for attempt in range(3):  # the free port can be taken between our check and the bind
            port, token = free_port(), secrets.token_hex(24)
            argv = cls.command(root_dir, work_dir, port, token)
            log_path = work_dir / f"jupyterlab-{attempt}.log"
            log = open(log_path, "wb")
            proc = subprocess.Popen(argv, cwd=root_dir, env=env, stdin=subprocess.DEVNULL,
                                    stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                                    preexec_fn=_die_with_parent)
            log.close()
            lab = cls(root_dir, work_dir, port, token, proc, log_path, argv, all_settings)
            try:
                lab._wait_ready(timeout)
                return lab
            except HarnessError as err:
                last_error = str(err)
                lab.stop()
                if "address already in use" not in lab.log_tail().lower():
                    break
        raise HarnessError(last_error)

    def api(self, path: str, method: str = "GET", timeout: float = 5.0) -> Any:
        """Call the REST API (``path`` like ``/api/status``) with the token; return its JSON."""
        req = urllib.request.Request(self.url + path, method=method,
                                     headers={"Authorization": f"token {self.token}"})
        with _OPENER.open(req, timeout=timeout) as resp:
            body = resp.read()
        return json.loads(body) if body else None

    def _wait_ready(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise HarnessError(f"JupyterLab exited with code {self.process.returncode} before "
                                   f"answering /api/status:\n{self.log_tail()}")
            with contextlib.suppress(OSError, ValueError):
                if self.api("/api/status", timeout=2).get("started"):
                    return
            time.sleep(0.2)
        raise HarnessError(f"JupyterLab did not answer /api/status within {timeout:.0f} s:\n"
                           f"{self.log_tail()}")

    def log_tail(self, lines: int = 60) -> str:
        """The last lines of the server's log (kernel stderr lands here too)."""
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return "(no log)"
        return "\n".join(text.splitlines()[-lines:])

    def stop(self, timeout: float = 10.0) -> None:
        """Shut the server and its kernels down; kill whatever is left. Safe to call twice."""
        if self.process.poll() is None:
            kids = _descendants(self.process.pid)
            with contextlib.suppress(OSError, ValueError):
                self.api("/api/shutdown", method="POST", timeout=5)  # also shuts kernels down
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self._signal_group(signal.SIGTERM)
                try:
                    self.process.wait(5)
                except subprocess.TimeoutExpired:
                    self._signal_group(signal.SIGKILL)
                    self.process.wait(5)
            # kernels run in sessions of their own: make sure none outlives the server
            for pid in kids:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.kill(pid, signal.SIGKILL)
        self._signal_group(signal.SIGKILL)

    def _signal_group(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.process.pid, sig)


def _die_with_parent() -> None:
    """In the child, before exec: get SIGTERM if the test process dies without stopping us
    (Linux; a no-op elsewhere). On SIGTERM the server shuts its kernels down."""
    with contextlib.suppress(Exception):
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def _descendants(pid: int) -> list[int]:
    """PIDs of all processes below ``pid`` (Linux /proc; empty elsewhere)."""
    parent: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, ValueError, IndexError):
            text = stat.read_text()
            parent[int(stat.parent.name)] = int(text[text.rindex(")") + 2:].split()[1])
    found, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        found += kids
        frontier += kids
    return found


# --------------------------------------------------------------------------- browser


def launch_chromium(playwright, profile_dir: Path, *, executable: str = CHROMIUM,
                    viewport: tuple[int, int] = (1280, 900), extra_args: list[str] = ()):
    """A headless Debian Chromium with a fresh profile in ``profile_dir``: a BrowserContext.

    Closing the context ends the browser process. ``extra_args`` go after
    :data:`CHROMIUM_ARGS` (e.g. ``--log-net-log=/tmp/net.json`` to see what it connects to).
    """
    if not (os.path.isfile(executable) and os.access(executable, os.X_OK)):
        raise HarnessError(f"no Chromium at {executable}: apt-get install -y chromium")
    profile_dir = Path(profile_dir)
    if profile_dir.exists() and any(profile_dir.iterdir()):
        raise HarnessError(f"the browser profile {profile_dir} must be a new, empty folder")
    profile_dir.mkdir(parents=True, exist_ok=True)
    return playwright.chromium.launch_persistent_context(
        str(profile_dir), executable_path=executable, headless=True, args=[*CHROMIUM_ARGS, *extra_args],
        viewport={"width": viewport[0], "height": viewport[1]}, service_workers="block",
        timeout=60_000)


@dataclass
class PageLog:
    """What a page said while the test ran: for failure messages and the offline check."""

    console: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    dialogs: list[str] = field(default_factory=list)
    offsite_requests: list[str] = field(default_factory=list)

    def summary(self, lines: int = 30) -> str:
        parts = []
        if self.errors:
            parts.append("page errors:\n  " + "\n  ".join(self.errors[-lines:]))
        if self.console:
            parts.append("browser console:\n  " + "\n  ".join(self.console[-lines:]))
        if self.offsite_requests:
            parts.append("requests off 127.0.0.1:\n  " + "\n  ".join(self.offsite_requests))
        return "\n".join(parts) or "(browser said nothing)"


def _is_local(url: str) -> bool:
    if not url.startswith(("http:", "https:", "ws:", "wss:")):
        return True  # blob:, data:, about:, chrome-extension: never leave the machine
    host = urllib.request.urlparse(url).hostname or ""
    return host in {"127.0.0.1", "localhost", "::1"}


def new_page(context):
    """A new instrumented page; its :class:`PageLog` is ``page.humocap_log``.

    beforeunload prompts (JupyterLab asks when a notebook has unsaved changes) are accepted
    so that a reload goes through; any other dialog is dismissed and logged.
    """
    context.add_init_script(INSTRUMENT_JS)  # once per context is enough; harmless twice
    page = context.new_page()
    log = PageLog()
    page.humocap_log = log
    page.on("console", lambda m: log.console.append(f"[{m.type}] {m.text}"[:500]))
    page.on("pageerror", lambda e: log.errors.append(str(e)[:500]))
    page.on("request", lambda r: None if _is_local(r.url) else log.offsite_requests.append(r.url))

    def on_dialog(dialog):
        log.dialogs.append(f"{dialog.type}: {dialog.message[:200]}")
        if dialog.type == "beforeunload":
            dialog.accept()
        else:
            dialog.dismiss()

    page.on("dialog", on_dialog)
    return page


# --------------------------------------------------------------------------- JupyterLab UI

_WAIT_APP_JS = """async () => {
  const app = window.jupyterapp;
  if (!app) return false;
  await app.started; await app.restored;
  return true;
}"""

_NOTEBOOK_STATE_JS = r"""() => {
  const app = window.jupyterapp;
  const panel = app ? app.shell.currentWidget : null;
  const nb = panel && panel.content && panel.content.widgets ? panel.content : null;
  const session = panel && panel.sessionContext;
  const kernel = session && session.session ? session.session.kernel : null;
  const cells = nb ? nb.widgets.filter(c => c.model.type === 'code') : [];
  const errors = [], stderr = [];
  const plain = t => String(t).replace(/\x1b\[[0-9;]*m/g, '');
  for (const c of cells) for (const o of c.model.outputs.toJSON()) {
    if (o.output_type === 'error')
      errors.push(plain((o.traceback || []).slice(-3).join('\n') || `${o.ename}: ${o.evalue}`).slice(-2000));
    else if (o.output_type === 'stream' && o.name === 'stderr')
      stderr.push(plain(o.text).slice(0, 2000));
  }
  return {
    id: panel ? panel.id : null,
    path: nb && panel.context ? panel.context.path : null,
    kernel: kernel ? kernel.name : null,
    status: kernel ? kernel.status : null,
    connection: kernel ? kernel.connectionStatus : null,
    counts: cells.map(c => c.model.executionCount),
    running: cells.filter(c => c.model.executionState === 'running').length,
    prompts: nb ? Array.from(panel.node.querySelectorAll('.jp-CodeCell .jp-InputArea-prompt'),
                             p => p.textContent.trim()) : [],
    errors, stderr,
  };
}"""


def notebook_state(page) -> dict:
    """The notebook in front, from JupyterLab's own models (not the DOM, which may window).

    Keys: ``id`` (its Lumino widget id), ``path``, ``kernel`` (name), ``status`` (idle,
    busy, ...), ``connection`` (connected, ...), ``counts`` (execution count of each code
    cell, None if not run), ``running`` (code cells queued or running), ``prompts`` (as
    shown), ``errors`` (tracebacks' last lines) and ``stderr`` (text written to stderr).
    """
    return page.evaluate(_NOTEBOOK_STATE_JS)


def _wait(page, predicate, timeout: float, what: str, poll: float = 0.1) -> dict:
    deadline = time.monotonic() + timeout
    state: dict = {}
    while True:
        state = notebook_state(page)
        if predicate(state):
            return state
        if time.monotonic() > deadline:
            raise HarnessError(f"timed out after {timeout:.0f} s waiting for {what}; notebook: "
                               f"{json.dumps(state)[:3000]}\n{page.humocap_log.summary()}")
        page.wait_for_timeout(poll * 1000)


def wait_app(page, timeout: float = 60.0) -> None:
    """Wait until ``window.jupyterapp`` exists and has restored its layout."""
    try:
        page.wait_for_function("() => !!window.jupyterapp", timeout=timeout * 1000)
    except Exception as err:  # playwright's TimeoutError
        raise HarnessError(f"JupyterLab did not start in the page within {timeout:.0f} s "
                           f"(is it started with --LabApp.expose_app_in_browser=True?): {err}\n"
                           f"{page.humocap_log.summary()}") from None
    page.evaluate(_WAIT_APP_JS)


_COMMS_JS = """async (plugin) => {
  const app = window.jupyterapp;
  const panel = app.shell.currentWidget;
  const kernel = panel && panel.sessionContext && panel.sessionContext.session
      ? panel.sessionContext.session.kernel : null;
  const plugin_ = await app.serviceManager.settings.fetch(plugin);   // as the server has it
  const user = plugin_.settings || (plugin_.data && plugin_.data.user) || {};
  const prop = ((plugin_.schema || {}).properties || {}).commsOverSubshells;
  const setting = user.commsOverSubshells !== undefined ? user.commsOverSubshells
                  : (prop ? prop.default : undefined);
  return {setting: setting === undefined ? null : setting,
          manager: app.serviceManager.kernels.commsOverSubshells === undefined ? null
                   : app.serviceManager.kernels.commsOverSubshells,
          kernel: kernel && kernel.commsOverSubshells !== undefined ? kernel.commsOverSubshells : null,
          subshells: kernel && kernel.supportsSubshells !== undefined ? kernel.supportsSubshells : null};
}"""


def comms_over_subshells(page) -> dict:
    """What the page uses: ``setting`` (the composite value of ``commsOverSubshells``),
    ``manager`` (what the kernel manager applies to new comms), ``kernel`` (the current
    notebook's kernel connection's value) and ``subshells`` (whether the kernel says it
    supports subshells); ``None`` where this JupyterLab has no such thing."""
    return page.evaluate(_COMMS_JS, KERNELS_PLUGIN)


def wait_kernel_idle(page, timeout: float = 60.0) -> dict:
    """Wait until the current notebook's kernel is connected and idle and no cell is queued
    or running; return :func:`notebook_state`."""
    return _wait(page, lambda s: s["status"] == "idle" and s["connection"] == "connected"
                 and s["running"] == 0, timeout, "an idle, connected kernel")


def open_notebook(page, lab: JupyterLab, name: str, timeout: float = 90.0) -> dict:
    """Open ``name`` (relative to the server's root) in JupyterLab; wait for its idle kernel."""
    page.goto(lab.lab_url(name), wait_until="domcontentloaded", timeout=timeout * 1000)
    return _ensure_open(page, name, timeout)


def _ensure_open(page, name: str, timeout: float) -> dict:
    wait_app(page, timeout)
    state = notebook_state(page)
    if state["path"] != name:  # e.g. a restored layout with another tab in front
        page.evaluate("name => window.jupyterapp.commands.execute('docmanager:open', {path: name})",
                      name)
    state = _wait(page, lambda s: s["path"] == name, timeout, f"{name} to be the current tab")
    page.locator(f"[id='{state['id']}'] .jp-Notebook").wait_for(state="visible",
                                                                 timeout=timeout * 1000)
    return wait_kernel_idle(page, timeout)


_RUN_ALL_JS = """async (timeoutMs) => {
  const run = window.jupyterapp.commands.execute('notebook:run-all-cells');
  const late = new Promise((_, reject) =>
      setTimeout(() => reject(new Error('notebook:run-all-cells still running')), timeoutMs));
  return await Promise.race([run, late]);
}"""


def run_all_cells(page, timeout: float = 120.0, via: str = "command") -> dict:
    """Run every cell of the current notebook, wait until all have run; return the state.

    ``via="command"`` executes JupyterLab's ``notebook:run-all-cells`` through
    ``window.jupyterapp.commands`` (the command behind Run > Run All Cells and the command
    palette; its promise settles when the last cell has replied, ``false`` if one raised).
    ``via="menu"`` clicks Run > Run All Cells, as a person would. Either way it then waits
    until every code cell has a new execution count, none is queued or running, and the
    kernel is idle. Raises :class:`HarnessError` if a cell raised; text written to stderr
    does not fail it but is in the returned ``state["stderr"]``.
    """
    before = notebook_state(page)
    old = max([c for c in before["counts"] if c is not None] or [0])
    ok = True
    if via == "command":
        ok = page.evaluate(_RUN_ALL_JS, timeout * 1000)
    elif via == "menu":
        page.locator("#jp-menu-panel .lm-MenuBar-itemLabel", has_text=re.compile(r"^Run$")).click()
        page.locator(".lm-Menu-itemLabel", has_text=re.compile(r"^Run All Cells$")).click()
    else:
        raise ValueError(f"via must be 'command' or 'menu', not {via!r}")

    def finished(s):
        return (s["status"] == "idle" and s["running"] == 0 and bool(s["counts"])
                and all(c is not None and c > old for c in s["counts"]))

    state = _wait(page, lambda s: finished(s) or bool(s["errors"]), timeout, "all cells to run")
    if state["errors"] or ok is False:
        raise HarnessError("running all cells failed:\n" + "\n---\n".join(state["errors"])
                           + f"\nnotebook: {json.dumps(state)[:3000]}\n{page.humocap_log.summary()}")
    return state


def reload_and_reopen(page, lab: JupyterLab, name: str, timeout: float = 90.0) -> dict:
    """Reload the browser tab (as F5 would) and wait for ``name`` to be open with an idle kernel.

    The notebook comes back as it is on disk (autosave is off), i.e. without the outputs of
    the previous run; its kernel is the same one, still running. Run the cells again to get
    the widgets back.
    """
    page.reload(wait_until="domcontentloaded", timeout=timeout * 1000)
    return _ensure_open(page, name, timeout)


# --------------------------------------------------------------------------- ipywidgets 8


def output_area(page):
    """The outputs of the notebook in front (widgets render in ``.jp-OutputArea-output``)."""
    panel_id = page.evaluate("() => window.jupyterapp.shell.currentWidget.id")
    return page.locator(f"[id='{panel_id}'] .jp-OutputArea-output")


def slider(page, description: str):
    """The ``IntSlider``/``FloatSlider`` whose description is exactly ``description``.

    ipywidgets 8 DOM: ``div.widget-slider`` > ``label.widget-label`` (the description),
    ``div.slider-container div.slider`` (noUiSlider, with ``div.noUi-handle[role=slider]``),
    ``div.widget-readout`` (the value, a contenteditable div -- there is no <input>).
    """
    label = page.locator("label.widget-label", has_text=re.compile(rf"^\s*{re.escape(description)}\s*$"))
    return output_area(page).locator(".widget-slider").filter(has=label)


def slider_handle(slider_locator):
    """The focusable noUiSlider handle (takes the arrow keys)."""
    return slider_locator.locator(".noUi-handle")


def slider_readout(slider_locator) -> str:
    """The value as the slider shows it."""
    return slider_locator.locator(".widget-readout").inner_text().strip()


def button(page, text: str):
    """The ``ipywidgets.Button`` whose label is exactly ``text`` (``button.widget-button``)."""
    return output_area(page).locator("button.widget-button").filter(
        has_text=re.compile(rf"^\s*{re.escape(text)}\s*$"))


def image(page, index: int = 0):
    """The ``index``-th ``ipywidgets.Image``: the ``<img class="widget-image">`` itself.

    ipywidgets 8 makes the view's own element an <img> with class ``widget-image`` (it is
    not inside a .widget-image box); its ``src`` is a ``blob:`` URL, a new one per update.
    """
    return output_area(page).locator("img.widget-image").nth(index)


def html_widget(page, pattern: str):
    """The ``ipywidgets.HTML`` whose text matches the regular expression ``pattern``
    (``re.search``): its ``div.widget-html-content``, which holds the HTML."""
    return output_area(page).locator(".widget-html .widget-html-content").filter(
        has_text=re.compile(pattern))


def dropdown(page, description: str):
    """The ``<select>`` of the ``ipywidgets.Dropdown`` whose description is exactly
    ``description`` (``div.widget-dropdown`` > ``label.widget-label`` + ``select``)."""
    return _select_of(page, "widget-dropdown", description)


def _select_of(page, widget_class: str, description: str):
    label = page.locator("label.widget-label", has_text=re.compile(rf"^\s*{re.escape(description)}\s*$"))
    return output_area(page).locator(f".{widget_class}").filter(has=label).locator("select")


def listbox(page, description: str):
    """The ``<select>`` of the ``ipywidgets.Select`` whose description is exactly
    ``description`` (``div.widget-select`` > ``label.widget-label`` + ``select``)."""
    return _select_of(page, "widget-select", description)


def accordion_header(page, title: str):
    """The clickable title bar of an ``ipywidgets.Accordion`` child, by its title (ipywidgets
    8: ``div.jupyter-widget-Collapse-header``; its parent gets ``jupyter-widget-Collapse-open``)."""
    return output_area(page).locator(".jupyter-widget-Collapse-header").filter(
        has_text=re.compile(rf"^\s*{re.escape(title)}\s*$"))


def set_slider_value(page, slider_locator, value) -> float:
    """Type ``value`` into the slider's readout and press Enter, as a person can in
    ipywidgets 8 (the readout is editable); return the Enter keydown time, like
    :func:`press_slider_key`."""
    readout = slider_locator.locator(".widget-readout")
    readout.fill(str(value))
    n = page.evaluate("() => window.__humocap.keys.length")
    readout.press("Enter")
    rec = page.evaluate("n => window.__humocap.keys[n] || null", n)
    if rec is None:
        raise HarnessError("the page saw no keydown for Enter on the slider readout")
    return rec["t"]


def keep_image_bytes(page, keep: bool = True) -> None:
    """Keep the bytes (base64) of each loaded blob image in the page, for pixel checks."""
    page.evaluate("keep => { window.__humocap.keepBytes = keep; }", keep)


def press_slider_key(page, handle, key: str = "ArrowRight") -> float:
    """Focus the slider handle and press ``key``; return the keydown time (``performance.now()``).

    The time is taken in the page, by a capturing keydown listener, just before noUiSlider
    handles the key.
    """
    handle.focus()
    n = page.evaluate("() => window.__humocap.keys.length")
    handle.press(key)
    rec = page.evaluate("n => window.__humocap.keys[n] || null", n)
    if rec is None:
        raise HarnessError(f"the page saw no keydown for {key!r} on the slider handle")
    return rec["t"]


@dataclass
class ImageChange:
    """A new image shown by an ``<img>``: its ``src`` and how long it took.

    ``load_ms``: from the key press (the latest keydown before the load, or ``pressed_at``)
    to the image's ``load`` event; ``decoded_ms``: to ``img.decode()`` resolving (ready to
    paint). ``sha256``/``size``: of the image bytes, for blob: URLs (``b64`` too, if
    :func:`keep_image_bytes` was called).
    """

    src: str
    load_ms: float
    decoded_ms: float | None
    sha256: str | None
    size: int | None
    b64: str | None


_WAIT_CHANGE_JS = """async (el, [prev, pressedAt, timeoutMs]) => {
  const h = window.__humocap;
  const t0 = performance.now();
  const sleep = ms => new Promise(r => setTimeout(r, ms));
  for (;;) {
    if (el.src && el.src !== prev) {
      const rec = h.loads.find(r => r.src === el.src);
      const hashed = !el.src.startsWith('blob:') || (rec && rec.sha256 !== null);
      if (rec && rec.t_decoded !== null && hashed) {
        let t = pressedAt;
        if (t === null) {
          const before = h.keys.filter(k => k.t <= rec.t_load);
          t = before.length ? before[before.length - 1].t : null;
        }
        return {src: rec.src, load_ms: t === null ? null : rec.t_load - t,
                decoded_ms: t === null || rec.t_decoded < 0 ? null : rec.t_decoded - t,
                sha256: rec.sha256, size: rec.size, b64: rec.b64, error: rec.error};
      }
    }
    if (performance.now() - t0 > timeoutMs)
      return {timeout: true, src: el.src, loaded: h.loads.slice(-3).map(r => r.src)};
    await sleep(2);
  }
}"""


def wait_image_change(page, img, previous_src: str, timeout: float = 10.0,
                      pressed_at: float | None = None) -> ImageChange:
    """Wait until ``img`` shows an image other than ``previous_src`` and it has loaded.

    Returns the new ``src`` and the time from the key press to its ``load`` event, measured
    in the page. Raises :class:`HarnessError` after ``timeout`` seconds.
    """
    res = img.evaluate(_WAIT_CHANGE_JS, [previous_src, pressed_at, timeout * 1000])
    if res.get("timeout"):
        raise HarnessError(f"the image did not change within {timeout:.1f} s (src {res['src']!r}, "
                           f"was {previous_src!r})\n{page.humocap_log.summary()}")
    if res["load_ms"] is None:
        raise HarnessError("the image changed, but no key press came before it")
    return ImageChange(res["src"], res["load_ms"], res["decoded_ms"], res["sha256"],
                       res["size"], res["b64"])


def percentile(values: list[float], q: float) -> float:
    """The ``q``-th percentile (0..100) by linear interpolation, like ``numpy.percentile``."""
    xs = sorted(values)
    if not xs:
        raise ValueError("no values")
    k = (len(xs) - 1) * q / 100
    lo = int(k)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (k - lo)


def copy_notebook(src: Path, root_dir: Path) -> Path:
    """Copy a notebook into the server's root (the tests never run one in the repository)."""
    root_dir.mkdir(parents=True, exist_ok=True)
    return Path(shutil.copy2(src, root_dir / Path(src).name))


def wait_for_json(path: Path, timeout: float, want=lambda data: True, what: str = "") -> Any:
    """Poll ``path`` until it holds JSON for which ``want(data)`` is true; return the data.

    For files the kernel writes atomically (so a read never sees half a file). Raises
    :class:`HarnessError` with the last content seen (or why it could not be read).
    """
    deadline = time.monotonic() + timeout
    last: Any = "(no file)"
    while True:
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError:
            last = "(no file)"
        except (OSError, ValueError) as err:
            last = f"(unreadable: {err})"
        else:
            last = data
            if want(data):
                return data
        if time.monotonic() > deadline:
            shown = json.dumps(last)[:3000] if not isinstance(last, str) else last
            raise HarnessError(f"{Path(path).name} did not get {what or 'the expected content'} "
                               f"within {timeout:.0f} s; last seen: {shown}")
        time.sleep(0.05)


def write_results_section(path: Path, heading: str, body: list[str],
                          title: str = "# Benchmark results") -> None:
    """Replace one section of ``benchmarks/RESULTS.md`` (the benchmarks' own writer)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(
        "humocap_benchmark_results", Path(__file__).resolve().parents[2] / "benchmarks" / "results.py")
    results = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(results)
    results.write_results_section(path, heading, body, title)
