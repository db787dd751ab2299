"""Every ``>>>`` example in the docstrings of ga/, dsr/ and workbench/ runs and is right.

The examples are part of the documentation: they must run as printed (pytest's
``--doctest-modules`` does the same, but would need the packages on ``testpaths``).  A module
that cannot be imported fails here too – a broken install must fail, not skip.
"""

import doctest
import importlib
import pkgutil

import pytest

FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _modules(package: str) -> list[str]:
    pkg = importlib.import_module(package)
    names = [package]
    for info in pkgutil.walk_packages(pkg.__path__, prefix=package + "."):
        if info.name.endswith("__main__"):
            continue  # running it is the CLI, not an example
        names.append(info.name)
    return sorted(names)


@pytest.mark.parametrize("package", ["ga", "dsr", "workbench"])
def test_docstring_examples_run(package):
    failures = []
    attempted = 0
    finder = doctest.DocTestFinder(exclude_empty=True)
    for name in _modules(package):
        module = importlib.import_module(name)
        runner = doctest.DocTestRunner(optionflags=FLAGS)
        for test in finder.find(module, name):
            runner.run(test, out=lambda text: failures.append(text))
        attempted += runner.tries
    assert attempted > 0, f"no examples found in {package}"
    assert not failures, "\n".join(failures)
