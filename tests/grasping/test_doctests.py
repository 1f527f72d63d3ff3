"""The examples in the grasping docstrings run and give what they show."""

from __future__ import annotations

import doctest

import pytest

from graspling.grasping import frame, hand, planner, strategies


@pytest.mark.parametrize("module", [frame, hand, planner, strategies])
def test_docstring_examples(module):
    failures, tried = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert tried > 0 and failures == 0
