"""The examples in the memory package's docstrings run and show what they claim."""

from __future__ import annotations

import doctest

import pytest

import graspling.memory as memory
from graspling.memory import perceptual, records, store, working


@pytest.mark.parametrize("module", [memory, records, store, perceptual, working], ids=lambda m: m.__name__)
def test_docstring_examples(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
