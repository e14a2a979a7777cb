"""Run a notebook for a test, then read the values it computed from its live kernel.

One job: execute ``notebooks/NAME.ipynb`` top to bottom in a fresh kernel with nbclient
(an error in any cell fails the run), keep that kernel alive after the last cell so the
test can ask for the notebook's own variables, and shut it down at the end::

    with execute_notebook("02_interpolation_methods.ipynb") as run:
        quarter = run.value("quarter")        # the notebook's dict, through JSON
        assert not run.stderr

Values cross as JSON: dicts (keys become strings), lists, numbers, strings, booleans and
None; numpy arrays and numpy scalars arrive as (nested) lists and Python numbers.  A test
compares them with numbers it computes itself, never with the notebook's printout.
"""

from __future__ import annotations

import os
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import nbformat
from nbclient import NotebookClient
from nbclient.util import run_sync

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"

#: matplotlib's Jupyter backend: figures become PNG outputs even when MPLBACKEND=Agg
INLINE = "module://matplotlib_inline.backend_inline"

# Evaluated in the kernel as a user expression, with EXPR replaced by the test's expression.
# The IPython JSON display object hands the value back as application/json: no repr to parse.
_AS_JSON = ("__import__('IPython.display', fromlist=['JSON']).JSON({'value': __import__('json').loads("
            "__import__('json').dumps((EXPR), default=lambda o: o.tolist()))})")


class NotebookError(AssertionError):
    """A value could not be read from the notebook's kernel (the expression failed there)."""


def cell_timeout(cell, default: int) -> int:
    """Seconds a cell may take: ``default`` (a hang guard), 15 for ``interact`` cells.

    nbclient sometimes misses the execute reply of a cell that writes into an Output widget
    (``interact`` does) until the cell's timeout expires, and then carries on normally
    (jupyter/nbclient#312; about 1 run in 10 here, also with a two-line notebook).  A short
    timeout bounds that stall; the widget cells themselves take well under a second.
    """
    return 15 if "interact(" in cell.source else default


def _stamp(s: str) -> float:
    return datetime.fromisoformat(s.replace("Z", "+00:00")).timestamp()


class NotebookRun:
    """An executed notebook whose kernel is still running; use as a context manager.

    Attributes
    ----------
    name : str
        The notebook's file name in ``notebooks/``.
    nb : nbformat.NotebookNode
        The notebook with the outputs of this run.
    wall_seconds : float
        Wall time of the whole run, kernel start included.
    """

    def __init__(self, name: str, nb, client: NotebookClient, wall_seconds: float) -> None:
        self.name, self.nb, self.wall_seconds = name, nb, wall_seconds
        self._client = client

    # ----------------------------------------------------------------- what the run printed
    @property
    def outputs(self) -> list[dict]:
        """Every output of every cell, in order."""
        return [out for cell in self.nb.cells for out in cell.get("outputs", [])]

    def _stream(self, name: str) -> list[str]:
        return [o["text"] for o in self.outputs if o.get("output_type") == "stream" and o.get("name") == name]

    @property
    def stdout(self) -> str:
        """Everything the cells printed (for readers; tests read values instead)."""
        return "".join(self._stream("stdout"))

    @property
    def stderr(self) -> list[str]:
        """The cells' stderr texts: warnings that spilled, tracebacks of handled errors."""
        return self._stream("stderr")

    @property
    def errors(self) -> list[dict]:
        """Error outputs (none unless the notebook allows errors: nbclient stops at one)."""
        return [o for o in self.outputs if o.get("output_type") == "error"]

    @property
    def images(self) -> list[dict]:
        """Outputs that show a PNG (figures, with the inline backend)."""
        return [o for o in self.outputs if "image/png" in o.get("data", {})]

    @property
    def kernel_seconds(self) -> float:
        """Time the kernel spent executing the code cells (nbclient's timing metadata)."""
        runs = [c.metadata["execution"] for c in self.nb.cells if c.cell_type == "code"]
        return sum(_stamp(r["shell.execute_reply"]) - _stamp(r["iopub.execute_input"]) for r in runs)

    # ----------------------------------------------------------------- what the run computed
    def value(self, expression: str) -> Any:
        """Evaluate ``expression`` in the notebook's namespace; its value through JSON.

        The expression runs as an IPython *user expression* (an expression, not statements;
        nothing is printed or added to the notebook's history).  Raises
        :class:`NotebookError` with the kernel's error if it fails or is not JSON-able.
        """
        kc = self._client.kc
        if kc is None:
            raise NotebookError(f"{self.name}: the kernel has been shut down")
        code = _AS_JSON.replace("EXPR", expression)
        msg_id = kc.execute("", silent=True, store_history=False, user_expressions={"v": code})
        reply = self._client.wait_for_reply(msg_id)
        if reply is None:
            raise NotebookError(f"{self.name}: no reply from the kernel for {expression!r}")
        result = reply["content"].get("user_expressions", {}).get("v", {})
        if result.get("status") != "ok":
            hint = (" (values cross as JSON: numbers, strings, lists, dicts, numpy arrays)"
                    if result.get("ename") in ("TypeError", "AttributeError") else "")
            raise NotebookError(f"{self.name}: {expression!r} failed in the notebook's kernel: "
                                f"{result.get('ename')}: {result.get('evalue')}{hint}")
        return result["data"]["application/json"]["value"]

    def values(self, *expressions: str) -> list[Any]:
        """:meth:`value` of each expression, in order."""
        return [self.value(e) for e in expressions]

    # ----------------------------------------------------------------- the kernel's end
    def close(self) -> None:
        """Shut the kernel down (idempotent)."""
        client = self._client
        km, kc = client.km, client.kc
        client.km = client.kc = None
        try:
            if km is not None and run_sync(km.is_alive)():
                run_sync(km.shutdown_kernel)(now=True)
        finally:
            if kc is not None:
                kc.stop_channels()

    def __enter__(self) -> NotebookRun:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def execute_notebook(name: str, *, timeout: int = 600, inline_figures: bool = True,
                     env: dict[str, str] | None = None) -> NotebookRun:
    """Execute ``notebooks/name`` in a fresh ``python3`` kernel; the kernel stays alive.

    Parameters
    ----------
    name : str
        File name in ``notebooks/``; the kernel's working directory is that folder.
    timeout : int
        Seconds any one cell may take before the run fails: a hang guard, not a speed
        test (``interact`` cells get 15 s, see :func:`cell_timeout`).
    inline_figures : bool
        Run matplotlib with its Jupyter backend, so figures are PNG outputs (as a reader
        sees them) even when the tests run with ``MPLBACKEND=Agg``.
    env : dict, optional
        The kernel's environment (default: this process's).

    Returns
    -------
    NotebookRun
        Close it (or use ``with``) to shut the kernel down.  If a cell fails, the kernel
        is shut down and nbclient's ``CellExecutionError`` propagates.
    """
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    env = dict(os.environ if env is None else env)
    if inline_figures:
        env["MPLBACKEND"] = INLINE
    client = NotebookClient(nb, timeout=timeout, timeout_func=lambda cell: cell_timeout(cell, timeout),
                            kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}})
    start = time.perf_counter()
    run = NotebookRun(name, nb, client, 0.0)
    try:
        client.execute(cleanup_kc=False, env=env)
    except BaseException:
        run.close()
        raise
    run.wall_seconds = time.perf_counter() - start
    return run
