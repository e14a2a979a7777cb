"""The render thread: one daemon thread that owns a scene (and its OpenGL context) and runs
every call on it, with coalesced (latest wins) submissions.

Why a thread of its own: an OpenGL context belongs to the thread that created it, and
VTK rendering from any other thread silently returns the previous image, while
JupyterLab 4.6 with ipykernel 7 delivers widget callbacks on other threads (DESIGN.md
§5).  :class:`RenderWorker` builds the scene on its thread and runs every job there.
It knows nothing about what the scene is (anything with an optional ``close()``), so
this module needs only the standard library.  Errors of submitted jobs are logged on the
``humocap.render`` channel, the render thread's.
"""

from __future__ import annotations

import collections
import concurrent.futures
import logging
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["RenderWorker"]

log = logging.getLogger("humocap.render")


class _Job:
    __slots__ = ("callback", "fn", "future")

    def __init__(self, fn: Callable[[Any], Any] | None, callback: Callable[[Any], Any] | None = None):
        self.fn, self.callback = fn, callback
        self.future: concurrent.futures.Future = concurrent.futures.Future()


class RenderWorker:
    """A daemon thread that owns a scene and its OpenGL context and runs every call on it.

    Parameters
    ----------
    factory : callable
        Called with no arguments **on the worker thread** to build the scene (e.g.
        ``lambda: humocap.render.HumanoidScene(skeleton, camera)``); its exceptions are
        re-raised here.
    name : str
        The thread's name.

    Notes
    -----
    Jobs are callables ``fn(scene)`` run one at a time in the order they arrive.
    :meth:`run` waits for its result; :meth:`submit` does not, and *coalesces*: a
    submitted job that has not started yet is replaced by the next :meth:`submit`
    (latest wins), so a burst of slider events costs one render after the one in
    flight.  Callbacks run on the worker thread.

    Examples
    --------
    >>> worker = RenderWorker(lambda: HumanoidScene(sk, cam))      # doctest: +SKIP
    >>> worker.submit(lambda s: (s.set_pose(tf), s.render_rgba())[1],
    ...               callback=show)                              # doctest: +SKIP
    """

    def __init__(self, factory: Callable[[], Any], *, name: str = "humocap-render"):
        self._cv = threading.Condition()
        self._jobs: collections.deque[_Job] = collections.deque()
        self._pending: _Job | None = None        # the submitted job not yet started
        self._closed = False
        ready: concurrent.futures.Future = concurrent.futures.Future()
        self._thread = threading.Thread(target=self._main, args=(factory, ready), name=name, daemon=True)
        self._thread.start()
        #: the scene the factory built (call it only through :meth:`run`/:meth:`submit`)
        self.scene = ready.result()

    def _main(self, factory: Callable[[], Any], ready: concurrent.futures.Future) -> None:
        try:
            scene = factory()
        except BaseException as exc:  # noqa: BLE001 - handed to the creating thread
            ready.set_exception(exc)
            return
        ready.set_result(scene)
        try:
            while True:
                with self._cv:
                    while not self._jobs:
                        self._cv.wait()
                    job = self._jobs.popleft()
                    if job is self._pending:
                        self._pending = None
                if job.fn is None:                  # close()
                    break
                if not job.future.set_running_or_notify_cancel():
                    continue
                try:
                    result = job.fn(scene)
                except BaseException as exc:
                    job.future.set_exception(exc)
                    if job.callback is not None:
                        log.error("RenderWorker: a submitted job failed", exc_info=exc)
                    continue
                job.future.set_result(result)
                if job.callback is not None:
                    try:
                        job.callback(result)
                    except Exception:
                        log.exception("RenderWorker: a callback failed")
        finally:
            close = getattr(scene, "close", None)
            if close is not None:
                close()

    def _put(self, job: _Job, coalesce: bool) -> concurrent.futures.Future:
        with self._cv:
            if self._closed:
                raise RuntimeError("RenderWorker: closed")
            if coalesce:
                if self._pending is not None:
                    self._jobs.remove(self._pending)
                    self._pending.future.cancel()
                self._pending = job
            self._jobs.append(job)
            self._cv.notify()
        return job.future

    def run(self, fn: Callable[[Any], Any]) -> Any:
        """Run ``fn(scene)`` on the worker thread and return its result (re-raising its error).

        Called from the worker thread itself (e.g. inside a job), ``fn`` runs at once.
        """
        if threading.current_thread() is self._thread:
            return fn(self.scene)
        return self._put(_Job(fn), coalesce=False).result()

    def submit(self, fn: Callable[[Any], Any],
               callback: Callable[[Any], Any] | None = None) -> concurrent.futures.Future:
        """Queue ``fn(scene)`` without waiting; a newer :meth:`submit` replaces it until it starts.

        Parameters
        ----------
        fn : callable
            ``fn(scene) -> result``, run on the worker thread.
        callback : callable, optional
            ``callback(result)``, run on the worker thread after ``fn`` succeeds; never
            called for a replaced job.  If ``fn`` raises, the error is logged
            (``logging`` channel ``humocap.render``) and kept in the returned future.

        Returns
        -------
        concurrent.futures.Future
            Cancelled if the job is replaced before it starts.
        """
        return self._put(_Job(fn, callback), coalesce=True)

    def close(self, timeout: float | None = 10.0) -> None:
        """Drop the pending submission, finish queued :meth:`run` jobs, close the scene, stop."""
        with self._cv:
            if self._closed:
                return
            self._closed = True
            if self._pending is not None:
                self._jobs.remove(self._pending)
                self._pending.future.cancel()
                self._pending = None
            self._jobs.append(_Job(None))
            self._cv.notify()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def __enter__(self) -> RenderWorker:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
