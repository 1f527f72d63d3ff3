"""The docstring examples of the tactile, haptic, shake and motion modules run as tests."""

from __future__ import annotations

import doctest

import pytest

from graspling.perception import haptic
from graspling.sim import motion, shake, tactile


@pytest.mark.parametrize("module", [tactile, haptic, shake, motion])
def test_docstring_examples(module):
    failures, tried = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert tried > 0 and failures == 0
