"""The examples in the MLDA modules' docstrings run and print what they say."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["graspling.concepts.mlda", "graspling.concepts.online_mlda", "graspling.concepts.pf_mlda",
           "graspling.concepts.word_recall",
           "graspling.concepts.clustering_metrics", "graspling.evaluation.multimodal"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
