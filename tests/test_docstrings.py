"""Docstrings in python-control's manner: a numpydoc Parameters section documents exactly
the parameters of its function.

Every public module-level function with a Parameters section must match its signature.
Functions without one are required to have it in the modules of STRICT (grown as modules
are brought up to standard). The tolerance lists hold what is not fixed yet; a test fails
when an entry of them is fixed, so they can only shrink.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil

import pytest

import workbench

# modules where every public function with parameters has a Parameters section
STRICT = ("workbench.files", "workbench.plotting", "workbench.report.notebooks",
          "workbench.sim.plots", "workbench.ident.plots", "workbench.certify.plots",
          "workbench.verify.plots", "workbench.parallel", "workbench.model.plant",
          "workbench.robust.augmented", "workbench.robust.cli", "workbench.robust.linear",
          "workbench.robust.montecarlo", "workbench.robust.plots", "workbench.robust.robustness",
          "workbench.status", "workbench.certify.certificate", "workbench.certify.engine",
          "workbench.certify.results", "workbench.certify.text", "workbench.certify.check")

# Parameters sections that do not match their signature yet (files other sessions edit)
MISMATCH_TOLERATED = {
    "workbench.ident.diagnose.diagnose",
    "workbench.ident.problem.choose_horizon",
    "workbench.ident.ranking.rank_effects",
    "workbench.ident.refit.refit",
    "workbench.ident.simulate.hidden_case",
    "workbench.sim.rig.step_error",
}


def documented(doc: str | None) -> list[str] | None:
    """Names in the numpydoc Parameters section of ``doc``, or None when it has none.

    >>> documented('''f.
    ...
    ... Parameters
    ... ----------
    ... a, b : float
    ...     Two numbers.
    ... **kwargs
    ...     Passed on.
    ...
    ... Returns
    ... -------
    ... float
    ... ''')
    ['a', 'b', 'kwargs']
    """
    if not doc:
        return None
    lines = inspect.cleandoc(doc).splitlines()
    for i in range(len(lines) - 1):
        if lines[i].strip() == "Parameters" and set(lines[i + 1].strip()) == {"-"}:
            names: list[str] = []
            for ln in lines[i + 2:]:
                if not ln.strip() or ln.startswith(" "):
                    continue
                if set(ln.strip()) == {"-"}:     # the previous line titled the next section
                    names.pop()
                    break
                names += [n.strip().lstrip("*") for n in ln.split(" : ")[0].split(",")]
            return names
    return None


def public_functions():
    for m in sorted(x.name for x in pkgutil.walk_packages(workbench.__path__, "workbench.")):
        mod = importlib.import_module(m)
        for name, fn in sorted(vars(mod).items()):
            if not name.startswith("_") and inspect.isfunction(fn) and fn.__module__ == m:
                yield f"{m}.{name}", m, fn


def problems() -> dict[str, str]:
    out = {}
    for qual, m, fn in public_functions():
        params = [p.name for p in inspect.signature(fn).parameters.values()]
        doc = documented(fn.__doc__)
        if doc is None:
            if params and m in STRICT:
                out[qual] = f"no Parameters section for {params}"
        elif sorted(doc) != sorted(params):
            out[qual] = f"documents {doc}, the signature has {params}"
    return out


PROBLEMS = problems()


def test_parameters_sections_match_signatures():
    assert {k: v for k, v in PROBLEMS.items() if k not in MISMATCH_TOLERATED} == {}


@pytest.mark.parametrize("qual", sorted(MISMATCH_TOLERATED))
def test_tolerated_entry_still_fails(qual):
    # fixed? then remove it from MISMATCH_TOLERATED
    assert qual in PROBLEMS


def test_the_check_is_not_vacuous():
    assert sum(documented(fn.__doc__) is not None for _, _, fn in public_functions()) > 50


def test_the_section_parser_example_runs():
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
    for t in doctest.DocTestFinder().find(documented, "documented",
                                          globs={"documented": documented}):
        runner.run(t)
    res = runner.summarize(verbose=False)
    assert res.attempted > 0 and res.failed == 0
