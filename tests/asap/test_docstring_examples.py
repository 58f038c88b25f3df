"""The Examples sections of the package's docstrings run and print what they show."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import asap

FLAGS = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS


def _modules_with_examples() -> list[str]:
    out = []
    for info in pkgutil.walk_packages(asap.__path__, "asap."):
        module = importlib.import_module(info.name)
        tests = doctest.DocTestFinder().find(module, module.__name__)
        if any(t.examples for t in tests):
            out.append(info.name)
    return out


MODULES = _modules_with_examples()


def test_the_package_has_examples_to_check():
    # the controller, the rates, the model, the statistics, ... document themselves by example
    assert len(MODULES) >= 5, MODULES


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run_as_shown(name):
    module = importlib.import_module(name)
    finder, runner = doctest.DocTestFinder(), doctest.DocTestRunner(optionflags=FLAGS)
    for test in finder.find(module, module.__name__):
        runner.run(test)
    failed, attempted = runner.summarize(verbose=False)
    assert attempted > 0 and failed == 0, f"{failed} of {attempted} examples in {name} failed"
