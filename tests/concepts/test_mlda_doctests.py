"""The examples in the MLDA modules' docstrings run and print what they say."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["concepts.mlda", "concepts.online_mlda", "concepts.pf_mlda", "concepts.word_recall",
           "concepts.clustering_metrics", "evaluation.multimodal"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
