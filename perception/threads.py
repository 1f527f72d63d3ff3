"""How many threads one perception call may use.

By default a call uses every core: Open3D's normal estimation and clustering run
on its thread pool, and the spin images of a view's keypoints are cut into one
block per core (:func:`graspling.perception.compute_spin_images`). That is the
fastest way to describe one view at a time. A program that describes many views
on several processes at once (the feature extraction of
:mod:`graspling.evaluation.features` with ``jobs=2``) wants each process on one
thread instead: threads of two processes that compete for two cores only add
their hand-over costs.

>>> with limit_threads(1):
...     thread_limit()
1
"""

from __future__ import annotations

import contextlib
import os

from graspling.errors import InvalidConfig

__all__ = ["limit_threads", "set_thread_limit", "thread_limit"]

_LIMIT: int | None = None


def thread_limit() -> int:
    """The threads a perception call may use now (the set limit, or the core count)."""
    return _LIMIT if _LIMIT is not None else max(1, os.cpu_count() or 1)


def set_thread_limit(threads: int | None) -> None:
    """Let perception calls use at most ``threads`` threads (None: one per core),
    Open3D's pool included."""
    global _LIMIT
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int)
                                or threads < 1):
        raise InvalidConfig(f"the thread limit must be a positive integer or None, got {threads!r}")
    import open3d as o3d

    _LIMIT = threads
    # Open3D takes a non-positive count as "every core"
    o3d.utility.set_max_threads(threads if threads is not None else 0)


@contextlib.contextmanager
def limit_threads(threads: int | None):
    """:func:`set_thread_limit` for the length of a ``with`` block."""
    before = _LIMIT
    set_thread_limit(threads)
    try:
        yield
    finally:
        set_thread_limit(before)
