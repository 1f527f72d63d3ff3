"""How many threads one perception call may use.

By default a call uses every core it may run on: Open3D's normal estimation and
clustering run on its thread pool, and the spin images of a view with enough
keypoints are cut into one block per core
(:func:`graspling.perception.compute_spin_images`). That is the fastest way to
describe one view at a time. A program that describes many views on several
processes at once (the feature extraction of :mod:`graspling.evaluation.features`
with ``jobs=2``) wants each process on one thread instead: threads of two processes
that compete for two cores only add their hand-over costs.

The limit belongs to the process (Open3D's pool is process-wide): set it once in
each worker process, not from threads that share one. Set it here rather than with
``open3d.utility.set_max_threads``, which this module overwrites.

>>> with limit_threads(1):
...     thread_limit()
1
"""

from __future__ import annotations

import contextlib
import numbers
import os

from graspling.errors import InvalidConfig

__all__ = ["limit_threads", "set_thread_limit", "thread_limit"]

_LIMIT: int | None = None


def _cores() -> int:
    """The cores this process may run on (its CPU affinity where the system tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def thread_limit() -> int:
    """The threads a perception call may use now: the limit set, or the process's cores."""
    return _LIMIT if _LIMIT is not None else _cores()


def set_thread_limit(threads: int | None) -> None:
    """Let perception calls in this process use at most ``threads`` threads.

    Parameters
    ----------
    threads : positive int, or None
        The limit, Open3D's thread pool included; None lifts it (one thread per core).

    Raises
    ------
    InvalidConfig
        ``threads`` is not a positive integer or None.
    """
    global _LIMIT
    if threads is not None and (isinstance(threads, bool)
                                or not isinstance(threads, numbers.Integral) or threads < 1):
        raise InvalidConfig(f"the thread limit must be a positive integer or None, got {threads!r}")
    import open3d as o3d

    _LIMIT = None if threads is None else int(threads)
    # Open3D takes 0 as "no limit"
    o3d.utility.set_max_threads(0 if _LIMIT is None else _LIMIT)


@contextlib.contextmanager
def limit_threads(threads: int | None):
    """:func:`set_thread_limit` for the length of a ``with`` block; the limit that held
    before is set again on leaving it (also when the block raises)."""
    before = _LIMIT
    set_thread_limit(threads)
    try:
        yield
    finally:
        set_thread_limit(before)
