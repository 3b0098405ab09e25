"""The ``>>>`` examples in the main docstrings run and print what they say."""

import doctest
import importlib

import pytest

MODULES = ["catmouse.envs.single", "catmouse.envs.batched",
           "catmouse.wrappers.single_agent", "catmouse.tasks"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    failed, attempted = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert failed == 0 and attempted > 0, (name, failed, attempted)
