"""The docstring examples of every module of the installed package."""

import doctest
import importlib
import pkgutil

import pytest

import lurempc

MODULES = sorted(m.name for m in pkgutil.walk_packages(lurempc.__path__, prefix="lurempc."))


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} docstring example(s) failed in {name}"


def test_the_examples_exist():
    """Guard against collecting nothing: the package documents itself with examples."""
    finder = doctest.DocTestFinder()
    examples = sum(len(t.examples) for name in MODULES for t in finder.find(importlib.import_module(name)))
    assert examples >= 30
