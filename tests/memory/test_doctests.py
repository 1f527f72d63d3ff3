"""The examples in the memory package's docstrings run and show what they claim."""

from __future__ import annotations

import doctest

import pytest

import memory
import memory.perceptual
import memory.records
import memory.store
import memory.working


@pytest.mark.parametrize("module", [memory, memory.records, memory.store, memory.perceptual,
                                    memory.working], ids=lambda m: m.__name__)
def test_docstring_examples(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
