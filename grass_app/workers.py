"""Background work for the app: a cancellable task on a QThreadPool with progress signals.

A :class:`Task` runs ``fn(ctx)`` off the Qt thread, where ``ctx.progress(done, total, text)``
reports progress and ``ctx.cancelled()`` says whether the user pressed Cancel. Results and errors
come back through Qt signals (queued onto the GUI thread); an exception never escapes into Qt:
core's GrassError becomes its message, anything else a message with the traceback.
"""
from __future__ import annotations

import threading
import time
import traceback
import weakref
from typing import Any, Callable

from PySide6 import QtCore

from core.errors import GrassError


class Requests:
    """Numbered requests of one kind (open a data set, load a model) that may finish in any order:
    the newest that succeeds wins. A result that arrives while a newer request is still pending
    waits for it, and is taken if that one fails; one older than the result taken is dropped."""

    def __init__(self) -> None:
        self.latest = 0  # the newest request's number
        self.adopted = 0  # the number of the result taken
        self._failed: set[int] = set()
        self._done: dict[int, Any] = {}

    def start(self) -> int:
        self.latest += 1
        return self.latest

    def succeeded(self, n: int, result) -> Any | None:
        """Record ``result`` of request ``n``; the result to take now, if any (see :meth:`settle`)."""
        if n > self.adopted:
            self._done[n] = result
        return self.settle()

    def failed(self, n: int) -> Any | None:
        """Record that request ``n`` failed; the result to take now, if any (an older one that waited)."""
        self._failed.add(n)
        return self.settle()

    def settle(self) -> Any | None:
        """The newest result that succeeded once every newer request has failed (it is then taken:
        :attr:`adopted`), or None (nothing new, or a newer request still pending)."""
        for n in range(self.latest, self.adopted, -1):
            if n in self._failed:
                continue  # failed: look at the request before it
            if n not in self._done:
                return None  # still pending: it may yet win
            self.adopted = n
            result = self._done[n]
            self._done = {k: v for k, v in self._done.items() if k > n}
            return result
        return None

    def pending(self) -> bool:
        """Whether a request newer than the result taken neither failed nor succeeded yet."""
        return any(n not in self._failed and n not in self._done for n in range(self.adopted + 1, self.latest + 1))


class Cancelled(Exception):
    """Raised inside a task (by ``ctx.check()``) to stop it early."""


class TaskContext:
    def __init__(self, task: "Task"):
        self._task = task

    def progress(self, done: int, total: int, text: str = "") -> None:
        self._task.signals.progress.emit(int(done), int(total), str(text))

    def partial(self, result: Any) -> None:
        """Hand a piece of the result to the GUI thread now (e.g. a batch of thumbnails)."""
        self._task.signals.partial.emit(result)

    def cancelled(self) -> bool:
        return self._task._cancel.is_set()

    def check(self) -> None:
        if self.cancelled():
            raise Cancelled()


class _Signals(QtCore.QObject):
    progress = QtCore.Signal(int, int, str)
    partial = QtCore.Signal(object)
    finished = QtCore.Signal(object)
    failed = QtCore.Signal(str)
    cancelled = QtCore.Signal()
    done = QtCore.Signal()  # after any of the three above


class Task(QtCore.QRunnable):
    def __init__(self, fn: Callable[[TaskContext], Any], title: str = "", cancellable: bool = True,
                 quiet: bool = False):
        super().__init__()
        self.quiet = quiet  # background work the user did not ask for: no progress bar, not "busy"
        self.cancellable = cancellable  # False: the Cancel button leaves it be (see TaskRunner.cancel_current)
        self.setAutoDelete(False)  # the runner keeps it until its signals have been delivered
        self.fn = fn
        self.title = title
        self.signals = _Signals()
        self._cancel = threading.Event()

    def cancel(self) -> None:
        self._cancel.set()

    def run(self) -> None:
        ctx = TaskContext(self)
        try:
            result = self.fn(ctx)
            if self._cancel.is_set():
                raise Cancelled()
        except Cancelled:
            self.signals.cancelled.emit()
        except GrassError as e:
            self.signals.failed.emit(str(e))
        except MemoryError:
            self.signals.failed.emit(f"{self.title or 'the task'} ran out of memory")
        except BaseException as e:  # never let an exception escape into Qt
            self.signals.failed.emit(f"unexpected error in {self.title or 'a background task'}: "
                                     f"{type(e).__name__}: {e}\n\n{traceback.format_exc()}")
        else:
            self.signals.finished.emit(result)
        finally:
            self.signals.done.emit()


class TaskRunner(QtCore.QObject):
    """Starts tasks on its own pool and tracks the running ones (for the progress bar and for
    a clean shutdown)."""

    changed = QtCore.Signal()  # a task started or ended
    progress = QtCore.Signal(str, int, int)  # text, done, total of the newest running task

    instances: "weakref.WeakSet[TaskRunner]" = weakref.WeakSet()  # for the tests' leak check

    def __init__(self, parent=None, guard: Callable[[Callable[[], None]], None] | None = None):
        super().__init__(parent)
        self.pool = QtCore.QThreadPool(self)
        self.pool.setMaxThreadCount(3)
        self.pool.setStackSize(8 << 20)  # (as Linux's main thread: some platforms give workers 512 KiB)
        # short model calls the user waits on (encoding an end point): a thread of their own, so
        # that they never queue behind indexing, sampling or thumbnails
        self.quick = QtCore.QThreadPool(self)
        self.quick.setMaxThreadCount(1)
        self.quick.setStackSize(8 << 20)
        self.running: list[Task] = []
        self._shut = False  # set by shutdown: later starts are refused (returned cancelled, not run)
        self.guard = guard or (lambda fn: fn())  # runs callbacks; the window's shows errors as dialogs
        TaskRunner.instances.add(self)

    def start(self, fn: Callable[[TaskContext], Any], title: str,
              on_done: Callable[[Any], None] | None = None,
              on_error: Callable[[str], None] | None = None,
              on_cancel: Callable[[], None] | None = None,
              on_partial: Callable[[Any], None] | None = None, priority: int = 0,
              cancellable: bool = True, quiet: bool = False, quick: bool = False) -> Task:
        """Run ``fn(ctx)`` in the pool; the callbacks run on the GUI thread (through ``guard``).
        Lower ``priority`` tasks (thumbnails: −1) wait behind the user's own requests.
        ``cancellable`` False: the Cancel button (:meth:`cancel_current`) does not stop it (what the
        app cannot do without, e.g. loading its model); the task's own ``cancel()`` still does.
        ``quiet``: work ahead of the user (prefetching), shown by no progress bar and not counted
        by :meth:`busy`; shutdown still waits for it. ``quick``: a short call the user waits on,
        run on its own thread, never behind the others."""
        task = Task(fn, title, cancellable, quiet)
        if self._shut:  # after shutdown (a timer that fired while the window closed): never run, never tracked
            task.cancel()
            return task
        g = self.guard
        if on_partial:
            task.signals.partial.connect(lambda r: g(lambda: on_partial(r)))
        if on_done:
            task.signals.finished.connect(lambda r: g(lambda: on_done(r)))
        if on_error:
            task.signals.failed.connect(lambda m: g(lambda: on_error(m)))
        if on_cancel:
            task.signals.cancelled.connect(lambda: g(on_cancel))
        task.signals.progress.connect(lambda d, t, s, task=task: self._on_progress(task, d, t, s))
        task.signals.done.connect(lambda task=task: self._finish(task))
        self.running.append(task)
        self.changed.emit()
        if not quiet:
            self.progress.emit(title, 0, 0)
        (self.quick if quick else self.pool).start(task, priority)
        return task

    def _shown(self) -> list[Task]:
        return [t for t in self.running if not t.quiet]

    def _on_progress(self, task: Task, done: int, total: int, text: str) -> None:
        shown = self._shown()
        if shown and task is shown[-1]:
            self.progress.emit(f"{task.title}: {text}" if text and text not in task.title else task.title, done, total)

    def _finish(self, task: Task) -> None:
        if task in self.running:
            self.running.remove(task)
        self.changed.emit()
        shown = self._shown()
        if shown:
            self.progress.emit(shown[-1].title, 0, 0)

    def busy(self) -> bool:
        """Whether work the user asked for is running (what the progress bar shows)."""
        return bool(self._shown())

    def can_cancel(self) -> bool:
        return any(t.cancellable and not t._cancel.is_set() for t in self._shown())

    def cancel_current(self) -> Task | None:
        """The Cancel button: stop the newest task the progress bar shows that may be stopped;
        the others (earlier requests, background work) go on. Returns the task, or None."""
        for t in reversed(self._shown()):
            if t.cancellable and not t._cancel.is_set():
                t.cancel()
                self.changed.emit()  # the button now names the next task, or hides
                return t
        return None

    def current_title(self) -> str | None:
        """The title of the task :meth:`cancel_current` would stop."""
        for t in reversed(self._shown()):
            if t.cancellable and not t._cancel.is_set():
                return t.title
        return None

    def cancel_all(self, everything: bool = False) -> None:
        """Stop every running task that may be stopped (``everything``: all, as at shutdown)."""
        for t in list(self.running):
            if everything or t.cancellable:
                t.cancel()

    def shutdown(self, timeout_ms: int = 10_000) -> bool:
        """Cancel everything and wait for the pool; True if it emptied in time. Tasks started after
        it are returned cancelled and never run."""
        self._shut = True
        self.cancel_all(everything=True)
        start = time.monotonic()
        ok = self.pool.waitForDone(timeout_ms)
        left = max(0, timeout_ms - int(1000 * (time.monotonic() - start)))  # one deadline for both pools
        ok = self.quick.waitForDone(left) and ok
        QtCore.QCoreApplication.processEvents()
        return ok
