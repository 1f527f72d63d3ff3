"""Graspling: open-ended perception, concept learning and grasping on point clouds.

Everything installs under this one name: :mod:`graspling.perception`,
:mod:`graspling.grasping`, :mod:`graspling.concepts`, :mod:`graspling.memory`,
:mod:`graspling.sim` and :mod:`graspling.evaluation` (the repository's top-level
folders of the same names). This package itself holds what all of them share:
the error hierarchy (:mod:`graspling.errors`), the configuration base
(:mod:`graspling.config`) and the version. It lives in the repository's
``core/`` folder, so that no folder named ``graspling`` in a working directory
stands in for the installed package.
"""

from .errors import *  # noqa: F401,F403
from .errors import __all__ as _error_names

__version__ = "0.1.0"

__all__ = ["__version__", *_error_names]
