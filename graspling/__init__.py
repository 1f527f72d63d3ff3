"""Graspling: open-ended perception, concept learning and grasping on point clouds.

The distribution installs the packages ``perception``, ``grasping``, ``concepts``,
``memory``, ``sim`` and ``evaluation`` side by side; this small package holds what
all of them share: the error hierarchy, configuration helpers and the version.
"""

from graspling.errors import *  # noqa: F401,F403
from graspling.errors import __all__ as _error_names

__version__ = "0.1.0"

__all__ = ["__version__", *_error_names]
