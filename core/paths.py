"""Where Graspling keeps what it can rebuild: the user cache directory."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_dir"]


def cache_dir(*parts: str) -> Path:
    """``$GRASPLING_CACHE`` (default ``~/.cache/graspling``), joined with ``parts``.

    Rendered datasets, generated meshes, the arm's URDF and feature caches live
    here, each in a subfolder of its own; nothing is written into the shared
    temporary directory under a fixed name.

    >>> import os
    >>> os.environ["GRASPLING_CACHE"] = "/data/cache"
    >>> str(cache_dir("features"))
    '/data/cache/features'
    >>> del os.environ["GRASPLING_CACHE"]
    """
    root = os.environ.get("GRASPLING_CACHE")
    base = Path(root).expanduser() if root else Path.home() / ".cache" / "graspling"
    return base.joinpath(*parts)
