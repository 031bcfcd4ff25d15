"""The docstring examples: every one in these modules runs as written (stdlib doctest), and the
public entry points the docs lead with each show at least one."""

import doctest
import importlib

import pytest

FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE

# module -> the public names whose docstring must carry an ``Examples:`` section
EXAMPLES = {
    "torchprox.social": ("SocialModel",),
    "torchprox.costmap": ("social_cost_map",),
    "torchprox.planning.trrt": ("plan_trrt",),
    "torchprox.export": ("export_model", "load_model"),
    "torchprox.validate": ("FieldChecks",),
    "torchprox.crowd": ("run_episode",),
}


def _doctests(module_name: str) -> list[doctest.DocTest]:
    return doctest.DocTestFinder().find(importlib.import_module(module_name))


@pytest.mark.parametrize("module_name", list(EXAMPLES))
def test_examples_run(module_name):
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    report: list[str] = []
    for test in _doctests(module_name):
        runner.run(test, out=report.append)
    assert runner.failures == 0, f"{runner.failures} of {runner.tries} examples failed:\n" + "".join(report)


@pytest.mark.parametrize(("module_name", "name"), [(m, n) for m, names in EXAMPLES.items() for n in names])
def test_public_function_has_an_example(module_name, name):
    found = {t.name: len(t.examples) for t in _doctests(module_name)}
    assert found.get(f"{module_name}.{name}", 0) > 0, f"{module_name}.{name} has no docstring example (>>>)"
