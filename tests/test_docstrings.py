"""Docstrings in python-control's manner: a numpydoc Parameters section documents exactly
the parameters of its function.

Every public module-level function with a Parameters section must match its signature.
Functions without one are required to have it in the modules of STRICT (grown as modules
are brought up to standard). The tolerance lists hold what is not fixed yet; a test fails
when an entry of them is fixed, so they can only shrink.

Annotations: every public module-level function (``lru_cache`` and ``contextmanager``
ones included) of the packages and modules in ANNOTATED annotates each parameter and its
return; the list can only grow.
"""

from __future__ import annotations

import ast
import doctest
import importlib
import inspect
import pkgutil
import sys
import typing
from pathlib import Path

import pytest

import workbench

# modules where every public function with parameters has a Parameters section
STRICT = ("workbench.files", "workbench.plotting", "workbench.report.notebooks",
          "workbench.sim.plots", "workbench.studies.plots", "workbench.ident.plots",
          "workbench.certify.plots", "workbench.verify.plots", "workbench.parallel", "workbench.model.plant",
          "workbench.robust.augmented", "workbench.commands.robust", "workbench.robust.linear",
          "workbench.robust.montecarlo", "workbench.robust.plots", "workbench.robust.robustness",
          "workbench.status", "workbench.certify.certificate", "workbench.certify.engine",
          "workbench.certify.results", "workbench.certify.text", "workbench.certify.check")

# packages and modules whose public functions annotate every parameter and the return
# (workbench.ident is not in it yet: a calibration study runs on that code)
ANNOTATED = ("workbench", "workbench.certify", "workbench.commands", "workbench.commands.tools", "workbench.ident",
             "workbench.design", "workbench.errors", "workbench.files", "workbench.gp",
             "workbench.model", "workbench.parallel", "workbench.plotting", "workbench.report",
             "workbench.robust", "workbench.sim", "workbench.status", "workbench.studies",
             "workbench.validate", "workbench.verify")

# Parameters sections that do not match their signature yet (files other sessions edit)
MISMATCH_TOLERATED: set[str] = set()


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


def annotated(m: str) -> bool:
    """Whether module ``m`` is under an entry of ANNOTATED (``workbench`` itself: its
    ``__init__`` only)."""
    return any(m == a or (a != "workbench" and m.startswith(a + ".")) for a in ANNOTATED)


def all_public_functions():
    """Like :func:`public_functions`, with decorated functions (``lru_cache``, ...) unwrapped."""
    for m in sorted(x.name for x in pkgutil.walk_packages(workbench.__path__, "workbench.")):
        mod = importlib.import_module(m)
        for name, obj in sorted(vars(mod).items()):
            fn = inspect.unwrap(obj) if callable(obj) else obj
            if not name.startswith("_") and inspect.isfunction(fn) and fn.__module__ == m:
                yield f"{m}.{name}", m, fn


def missing_annotations(fn) -> list[str]:
    """Parameters of ``fn`` without an annotation, plus ``"return"`` when it has none.

    >>> def f(a: int, b, *args, c: float = 1.0, **kw) -> None: ...
    >>> missing_annotations(f)
    ['b', 'args', 'kw']
    >>> def g(a: int): ...
    >>> missing_annotations(g)
    ['return']
    """
    sig = inspect.signature(fn)
    out = [p.name for p in sig.parameters.values() if p.annotation is inspect.Parameter.empty]
    return out + (["return"] if sig.return_annotation is inspect.Signature.empty else [])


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


@pytest.mark.parametrize("helper", [documented, missing_annotations])
def test_the_helpers_examples_run(helper):
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
    for t in doctest.DocTestFinder().find(helper, helper.__name__,
                                          globs={helper.__name__: helper}):
        runner.run(t)
    res = runner.summarize(verbose=False)
    assert res.attempted > 0 and res.failed == 0


def test_public_functions_are_annotated():
    bad = {q: missing_annotations(fn) for q, m, fn in all_public_functions() if annotated(m)}
    assert {q: v for q, v in bad.items() if v} == {}


def annotation_namespace(m: str) -> dict:
    """Globals of module ``m`` plus what its ``if TYPE_CHECKING:`` block imports."""
    ns = dict(vars(sys.modules[m]))
    for node in ast.parse(Path(sys.modules[m].__file__).read_text()).body:
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            exec(compile(ast.Module(body=node.body, type_ignores=[]), m, "exec"), ns)
    return ns


def test_annotations_name_real_types():
    bad, spaces = {}, {}
    for q, m, fn in all_public_functions():
        if annotated(m):
            ns = spaces.setdefault(m, annotation_namespace(m))
            try:
                typing.get_type_hints(fn, globalns=ns)
            except Exception as exc:       # an unknown name, a typo in a type expression
                bad[q] = f"{type(exc).__name__}: {exc}"
    assert bad == {}


def test_the_annotation_check_is_not_vacuous():
    checked = [q for q, m, _ in all_public_functions() if annotated(m)]
    assert len(checked) > 250
    assert "workbench.design.derive.functions" in checked      # an lru_cache function
    assert "workbench.files.deferred_signals" in checked       # a contextmanager
    assert annotated("workbench.ident.evidence.compare") and not annotated("workbench.identity")
