"""A pipelined runner of per-frame stages: one thread per stage, frames handed on in order.

Given the stages as callables ``stage(item)`` (one item per frame, e.g. a
:class:`device.work.FrameWork` that each stage fills), :class:`Pipeline` runs each stage on its
own thread and passes every item through the stages in the given order::

    submit(k) -> [odometry] -> [place] -> [layout] -> sink(k)
                  frame k+1     frame k    frame k-1

- each stage's calls are serialized and in frame order (a stage is called by its thread only), so
  a stateful stage (a tracker, a temporal filter) sees the frames as a loop would;
- different stages run at once on different threads: frame k + 1's odometry beside frame k's
  place. This pays only where the stages release the GIL (``pipeline``'s numba kernels are
  ``nogil``, OpenCV releases it); ``pipeline`` itself stays thread-free;
- the items leave the last stage (and reach ``sink``) in the order they were submitted;
- bounded: between two stages (and before the first) at most ``depth`` items wait; ``submit``
  blocks while the first stage's inbox is full (``block=False``: returns False instead), so a
  slow stage holds the producer back instead of filling memory. At most
  ``len(stages) * (depth + 1)`` items are inside at once;
- an exception in a stage: with ``on_error``, ``on_error(name, item, exc)`` is called on the
  stage's thread and the item goes on to the next stage (the daemon's "one bad frame must not end
  the run"); without it, the pipeline stops and the next ``submit`` or ``close`` raises
  :class:`StageError`, which names the stage and the item's index;
- :meth:`close` lets every submitted item through and joins the threads; :meth:`cancel` drops
  what waits and joins them. Use it as a context manager (``close`` on leaving, ``cancel`` on an
  exception).

Each stage's thread CPU time (``time.thread_time_ns``) and wall time of every call are kept in
:attr:`Pipeline.stats` (the last ``history`` calls): a stage's own cost, free of the other
stages' threads.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

#: the end of the items (passed down the stages by :meth:`Pipeline.close`)
_END = object()


class StageError(RuntimeError):
    """A stage raised: ``stage`` (its name), ``index`` (the item's submission index, from 0)."""

    def __init__(self, stage: str, index: int, error: BaseException) -> None:
        super().__init__(f"stage {stage!r} failed on item {index}: {type(error).__name__}: {error}")
        self.stage = stage
        self.index = index
        self.error = error


class PipelineClosedError(RuntimeError):
    """``submit`` after :meth:`Pipeline.close` or :meth:`Pipeline.cancel`."""


@dataclass
class StageStats:
    """What one stage's thread measured (ms per call, the last ``history`` calls)."""

    name: str
    calls: int = 0
    failures: int = 0
    cpu_ms: collections.deque = field(default_factory=collections.deque)
    wall_ms: collections.deque = field(default_factory=collections.deque)


class _Channel:
    """A bounded FIFO between two threads; :meth:`abort` wakes every waiter (they get False)."""

    def __init__(self, size: int, aborted: threading.Event) -> None:
        self._items: collections.deque = collections.deque()
        self._size = size
        self._cond = threading.Condition()
        self._aborted = aborted

    def put(self, item: Any, block: bool = True, force: bool = False) -> bool:
        """Add ``item``; False if it was not added (full and not blocking, or aborted).
        ``force`` adds past the bound (the end marker, so that close never waits on it)."""
        with self._cond:
            while len(self._items) >= self._size and not force:
                if self._aborted.is_set() or not block:
                    return False
                self._cond.wait()
            if self._aborted.is_set():
                return False
            self._items.append(item)
            self._cond.notify_all()
            return True

    def get(self) -> tuple[bool, Any]:
        """``(True, item)``, waiting for one; ``(False, None)`` once aborted."""
        with self._cond:
            while not self._items:
                if self._aborted.is_set():
                    return False, None
                self._cond.wait()
            if self._aborted.is_set():
                return False, None
            item = self._items.popleft()
            self._cond.notify_all()
            return True, item

    def wake(self) -> None:
        with self._cond:
            self._cond.notify_all()


class Pipeline:
    """Run ``stages`` on one thread each, items through them in order (see the module docstring).

    Parameters
    ----------
    stages
        ``(name, callable)`` pairs in processing order; each callable takes one item (its return
        value is ignored: a stage fills the item). Names must be unique.
    sink
        Called with each item after the last stage, in submission order, on the last stage's
        thread (None: nothing; the items are the caller's objects, already filled).
    depth
        Items waiting before each stage at most (>= 1).
    on_error
        ``on_error(stage name, item, exception)`` for a stage's exception (then the item goes
        on); None: the pipeline stops and :class:`StageError` is raised to the caller.
    history
        Calls whose times each :class:`StageStats` keeps.

    Raises
    ------
    ValueError
        No stages, a duplicate name, a callable that is not callable, ``depth`` < 1.
    """

    def __init__(
        self,
        stages: Sequence[tuple[str, Callable[[Any], Any]]],
        *,
        sink: Callable[[Any], Any] | None = None,
        depth: int = 1,
        on_error: Callable[[str, Any, BaseException], Any] | None = None,
        history: int = 100_000,
    ) -> None:
        stages = list(stages)
        if not stages:
            raise ValueError("Pipeline: expected at least one (name, callable) stage")
        names = [name for name, _ in stages]
        if len(set(names)) != len(names):
            raise ValueError(f"Pipeline: stage names must be unique, got {names}")
        for name, fn in stages:
            if not callable(fn):
                raise ValueError(f"Pipeline: stage {name!r} is not callable: {fn!r}")
        if int(depth) < 1:
            raise ValueError(f"Pipeline: depth must be >= 1, got {depth}")
        self._stages = stages
        self._sink = sink
        self._on_error = on_error
        self._aborted = threading.Event()
        self._inboxes = [_Channel(int(depth), self._aborted) for _ in stages]
        self.stats = {
            name: StageStats(
                name,
                cpu_ms=collections.deque(maxlen=history),
                wall_ms=collections.deque(maxlen=history),
            )
            for name in names
        }
        self._error: StageError | None = None
        self._error_lock = threading.Lock()
        self._lock = threading.Lock()  # held by submit (one producer at a time)
        self._submitted = 0
        self._closed = False
        self._threads = [
            threading.Thread(target=self._run, args=(i,), name=f"stage-{name}", daemon=True)
            for i, (name, _) in enumerate(stages)
        ]
        for thread in self._threads:
            thread.start()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"Pipeline({[n for n, _ in self._stages]}, {state}, submitted={self._submitted})"

    @property
    def submitted(self) -> int:
        """Items accepted by :meth:`submit` so far."""
        return self._submitted

    def submit(self, item: Any, block: bool = True) -> bool:
        """Hand ``item`` to the first stage; waits while its inbox is full (``block=False``:
        returns False instead). True when accepted.

        Raises
        ------
        StageError
            A stage failed earlier (without ``on_error``).
        PipelineClosedError
            After :meth:`close` or :meth:`cancel`.
        """
        self._raise_error()
        if self._closed:
            raise PipelineClosedError("Pipeline: submit after close")
        if item is _END:
            raise ValueError("Pipeline: that object is the pipeline's own end marker")
        with self._lock:  # one producer at a time keeps the submission index the queue order
            index = self._submitted
            if not self._inboxes[0].put((index, item), block=block):
                self._raise_error()
                if self._aborted.is_set():
                    raise PipelineClosedError("Pipeline: cancelled")
                return False
            self._submitted += 1
        return True

    def close(self) -> None:
        """Let every submitted item through all the stages, then join the threads.

        Raises
        ------
        StageError
            A stage failed (without ``on_error``); the other threads are stopped first.
        """
        if not self._closed:
            self._closed = True
            self._inboxes[0].put(_END, force=True)
        self._join()
        self._raise_error()

    def cancel(self) -> None:
        """Drop the items that wait, stop the threads (after their current call) and join them."""
        self._closed = True
        self._abort()
        self._join()

    def __enter__(self) -> Pipeline:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.cancel()

    # ------------------------------------------------------------------------ internals
    def _abort(self) -> None:
        self._aborted.set()
        for inbox in self._inboxes:
            inbox.wake()

    def _join(self) -> None:
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join()

    def _raise_error(self) -> None:
        if self._error is not None:
            raise self._error

    def _run(self, i: int) -> None:
        name, fn = self._stages[i]
        stats = self.stats[name]
        inbox = self._inboxes[i]
        outbox = self._inboxes[i + 1] if i + 1 < len(self._inboxes) else None
        while True:
            ok, entry = inbox.get()
            if not ok:
                return
            if entry is _END:
                if outbox is not None:
                    outbox.put(_END, force=True)
                return
            index, item = entry
            c0, w0 = time.thread_time_ns(), time.perf_counter_ns()
            try:
                fn(item)
            except Exception as exc:  # reported with the stage's name, or handed to on_error
                stats.failures += 1
                if self._on_error is None or not self._report(name, index, item, exc):
                    self._fail(StageError(name, index, exc), exc)
                    return
            stats.calls += 1
            stats.cpu_ms.append((time.thread_time_ns() - c0) / 1e6)
            stats.wall_ms.append((time.perf_counter_ns() - w0) / 1e6)
            if outbox is not None:
                if not outbox.put(entry):
                    return  # aborted
            elif self._sink is not None:
                try:
                    self._sink(item)
                except Exception as exc:
                    self._fail(StageError("sink", index, exc), exc)
                    return

    def _report(self, name: str, index: int, item: Any, exc: Exception) -> bool:
        """on_error's call; False if it raised (then the pipeline stops)."""
        try:
            self._on_error(name, item, exc)
        except Exception as err:
            self._fail(StageError(name, index, err), err)
            return False
        return True

    def _fail(self, error: StageError, cause: BaseException) -> None:
        error.__cause__ = cause
        with self._error_lock:
            if self._error is None:
                self._error = error
        self._abort()


__all__ = ["Pipeline", "PipelineClosedError", "StageError", "StageStats"]
