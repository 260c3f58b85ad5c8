"""The docstring Examples of the main entry points run, and print what they say they print.

Each example runs from the repository root (it reads sample_data/movie.tif, the bundled sample
movie) with the names of its own module in scope, as ``python -m doctest`` would. An entry
point whose Examples are missing, or skipped with ``+SKIP``, fails: the examples are meant to
be run.
"""

from __future__ import annotations

import doctest
import importlib
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: module -> the functions whose Examples are run
ENTRY_POINTS = {
    "tissuestress.io.movies": ["open_movie", "read_frames"],
    "tissuestress.junctions.graph": ["extract"],
    "tissuestress.stress.inference": ["infer"],
    "tissuestress.workflow.pipeline": ["run"],
    "tissuestress.theory.powerlaw": ["fit"],
    "tissuestress.sim.shear": ["shear"],
}
CASES = [(m, f) for m, names in ENTRY_POINTS.items() for f in names]


@pytest.mark.skipif(not (ROOT / "sample_data" / "movie.tif").is_file(),
                    reason="needs the repository's sample_data/")
@pytest.mark.parametrize("module, name", CASES, ids=[f"{m}.{f}" for m, f in CASES])
def test_docstring_examples_run(module, name, monkeypatch):
    mod = importlib.import_module(module)
    func = getattr(mod, name)
    assert "+SKIP" not in (func.__doc__ or ""), f"{module}.{name}: a skipped example"
    tests = doctest.DocTestFinder(recurse=False).find(func, name, globs=dict(vars(mod)))
    examples = [ex for t in tests for ex in t.examples]
    assert examples, f"{module}.{name} has no Examples"
    monkeypatch.chdir(ROOT)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the examples' warnings are not their output
        for t in tests:
            runner.run(t, out=out.append)
    result = runner.summarize(verbose=False)
    assert result.attempted == len(examples)
    assert result.failed == 0, "".join(out)


def test_a_wrong_example_fails():
    """The runner above would catch an example whose printed value is wrong."""

    def f():
        """
        >>> 1 + 1
        3
        """

    (t,) = doctest.DocTestFinder().find(f, "f", globs={})
    runner = doctest.DocTestRunner()
    runner.run(t, out=lambda s: None)
    assert runner.summarize(verbose=False).failed == 1
