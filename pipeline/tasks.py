"""Independent pieces of work mapped in order: serially here, or on a cluster by the caller.

An evaluation or a training run that renders or describes many frames hands its pieces to a
:data:`Mapper`: ``mapper(fn, calls)`` returns ``[fn(*args) for args in calls]``, in order. The
default, :func:`serial_map`, is that list comprehension; ``omnihelm batch`` passes one that runs
each call as a Dask task (:mod:`device.batch`), so ``fn`` must be a module-level function and its
arguments picklable. The results are the same either way: the pieces are pure.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

#: ``mapper(fn, calls) -> [fn(*args) for args in calls]`` (see the module docstring)
Mapper = Callable[[Callable[..., Any], Sequence[tuple]], list]


def serial_map(fn: Callable[..., Any], calls: Sequence[tuple]) -> list:
    """``[fn(*args) for args in calls]``: the mapper of a single process."""
    return [fn(*args) for args in calls]


def chunks(n: int, size: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` covering ``range(n)`` in pieces of at most ``size``."""
    if size < 1:
        raise ValueError(f"chunk size {size}: expected >= 1")
    return [(a, min(n, a + size)) for a in range(0, n, size)]


__all__ = ["Mapper", "chunks", "serial_map"]
