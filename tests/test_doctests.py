"""The examples in the package's docstrings run, and print what they say."""

import doctest
import importlib
import pkgutil

import pytest

import pencilstudio


def modules_with_examples():
    names = [pencilstudio.__name__]
    names += [m.name for m in pkgutil.walk_packages(pencilstudio.__path__, "pencilstudio.")]
    found = []
    for name in sorted(names):
        if name.endswith("__main__"):
            continue
        module = importlib.import_module(name)
        if any(t.examples for t in doctest.DocTestFinder().find(module)):
            found.append(name)
    return found


EXAMPLES = modules_with_examples()


def test_the_examples_are_found():
    assert {"pencilstudio.core.grid", "pencilstudio.core.texture"} <= set(EXAMPLES)


@pytest.mark.parametrize("name", EXAMPLES)
def test_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"
