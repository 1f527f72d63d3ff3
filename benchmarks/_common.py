"""What the benchmarks share: where the real data lives, and a plain wall-clock median.

The benchmarks are scripts (``python benchmarks/NAME.py --out DIR``) that import
the installed ``graspling``; this module sits beside them, so they import it by
its plain name.
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The real scans and meshes (``$GRASPLING_SHARED_DATA``, default ``../shared/data``).
SHARED_DATA = Path(os.environ.get("GRASPLING_SHARED_DATA", ROOT.parent / "shared" / "data"))


def median_time(fn, repeats: int) -> float:
    """Median wall-clock seconds of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)
