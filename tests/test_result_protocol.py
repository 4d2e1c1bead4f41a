"""One result protocol: every result type has ``to_dict()``, ``text()`` and ``plot(ax=None)``.

The rule that finds the result types (no list of them is kept anywhere): every dataclass
named in the ``__all__`` of a workbench module outside the command layer whose name ends
with one of :data:`workbench.protocol.RESULT_SUFFIXES` (``Result``, ``Summary``,
``Certificate``, ``Claim``, ``Map``, ``Check``, ``Analysis``, ``Response``), or that has a
``to_dict()`` (a part of a result with its own JSON form: a margin, a rate, a candidate,
the horizon, a gain set). A new result
type is found by the same rule and must answer the three methods; the cheap ones are built
here and each method is run on them.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import inspect
import json
import pkgutil

import numpy as np
import pytest

import workbench
from workbench.files import to_jsonable
from workbench.protocol import RESULT_SUFFIXES, ResultProtocol, dict_text, scalar_entries


def result_types() -> dict[str, type]:
    """Every result type by its qualified name (the rule of the module docstring)."""
    out = {}
    for info in pkgutil.walk_packages(workbench.__path__, "workbench."):
        m = info.name
        if m == "workbench.__main__" or m == "workbench.commands" \
                or m.startswith("workbench.commands."):
            continue
        mod = importlib.import_module(m)
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name, None)
            if (isinstance(obj, type) and dataclasses.is_dataclass(obj)
                    and (name.endswith(RESULT_SUFFIXES)
                         or callable(getattr(obj, "to_dict", None)))):
                out[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return out


TYPES = result_types()


def test_the_rule_finds_the_results_of_every_package():
    names = {q.rpartition(".")[2] for q in TYPES}
    # one result of each package's public API (the rule would miss them if it broke)
    assert {"Certificate", "CheckResult", "VerifyResult", "AuditResult", "SimResult",
            "ModelResponse", "DiagnoseResult", "ModelCheck", "RobustnessResult",
            "MonteCarloResult", "SweepResult", "ReportResult"} <= names
    assert len(TYPES) >= 50


@pytest.mark.parametrize("qual", sorted(TYPES))
def test_every_result_type_has_the_protocol(qual):
    cls = TYPES[qual]
    assert issubclass(cls, ResultProtocol), f"{qual} does not take the result protocol"
    for meth in ("to_dict", "text", "plot"):
        assert callable(getattr(cls, meth, None)), f"{qual} has no {meth}()"
    ax = inspect.signature(cls.plot).parameters.get("ax")
    assert ax is not None and ax.default is None, f"{qual}.plot takes no ax=None"
    assert "to_json" not in vars(cls), f"{qual}: to_dict() is the JSON, not to_json()"


# ------------------------------------------------------------------ small instances
def _lyapunov(ok=True):
    from workbench.certify.proofs import LyapunovCheck

    checks = [{"name": "P > 0", "passed": True, "detail": "smallest eigenvalue 0.5"},
              {"name": "Lyapunov inequality", "passed": ok, "detail": "largest bound -1"}]
    return LyapunovCheck(ok=ok, reasons=[] if ok else ["Lyapunov inequality: violated"],
                         checks=checks, margin=0.25 if ok else -0.1, bound=-1.0 if ok else 0.3,
                         worst_alpha=0.4, cell_bounds=np.array([-1.0, -0.5, 0.3 - 0.6 * ok]),
                         cond_P=12.0)


def _nonexistence():
    from workbench.certify.proofs import NonexistenceCheck

    return NonexistenceCheck(ok=False, lam_min=-2e-3, reasons=["S is not positive definite"])


def _check_result():
    from workbench.certify.check import CheckResult

    return CheckResult(ok=False, reasons=["the digest does not match"], lyapunov=_lyapunov(False),
                       verified=["P: symmetric"])


def _check_result_unread():
    from workbench.certify.check import CheckResult

    return CheckResult(ok=False, reasons=["not a JSON file"])


def _range_map():
    from workbench.certify.results import RangeMap

    return RangeMap(system="controller", parameter="s_R", values=np.array([-5.0, -10.0]),
                    alpha_max=np.array([1.2, 1.1]), alpha_nonexistence=np.array([np.nan, 1.3]),
                    limited_by=["domain", "kappa"], gamma=np.array([2.0, 4.0]),
                    gamma_alpha=np.array([0.6, 0.55]), gamma_fraction=0.5)


def _response():
    from workbench.ident.fitting.simulate import ModelResponse

    t = np.arange(50) * 0.01
    return ModelResponse(time=t, states=np.zeros((50, 4)), inputs=np.sin(t),
                         outputs=np.column_stack([np.cos(t), np.sin(t)]))


def _sim(swingup: bool):
    from workbench.sim.loop import SimResult

    n = 40
    t = np.arange(n) * 0.01
    info = ({"t_switch": 0.2, "max_abs_x": 0.1, "rail_half_length": 0.5} if swingup
            else {"max_tracking_error": 1e-3})
    return SimResult(time=t, states=np.column_stack([np.pi - t, np.zeros(n), 0.1 * t,
                                                     np.zeros(n)]),
                     inputs=np.ones(n), outputs=0.1 * t, reference=0.1 * t + 1e-4,
                     estimates=np.zeros((n, 5)), measurements=np.zeros((n, 2)),
                     record={"x": 0.1 * t}, phase=np.zeros(n), mode="observer", seed=1,
                     info=info)


def _smoother():
    from workbench.sim.smoother import SmootherResult

    t = np.arange(30) * 0.01
    states = np.zeros((30, 5))
    states[:, 4] = np.sin(t)
    return SmootherResult(time=t, states=states, std=np.full((30, 5), 0.1), filtered=states,
                          log_likelihood=12.5, q={"tau": 1.0}, info={"tau_rmse": 0.1})


def _check_summary():
    from workbench.status import Verdict
    from workbench.verify.pointwise import CheckSummary

    return CheckSummary(name="controller_poles", what="poles at -s_R", status=Verdict.HOLDS,
                        worst=1e-12, worst_alpha=0.3, tolerance=1e-8, degraded_from=None, why="",
                        extra={"floor": 1e-13})


@functools.lru_cache(maxsize=1)
def _claim():
    """The paper's claim on |alpha| <= 0.5 rad and the LMI's certificate beside it (3 s)."""
    from workbench.certify import paper_claim_check
    from workbench.model.params import Parameters

    return paper_claim_check(Parameters.default(), 0.5, "controller")


INSTANCES = {
    "PaperClaim": _claim, "Certificate": lambda: _claim().lmi,
    "LyapunovCheck": _lyapunov, "NonexistenceCheck": _nonexistence,
    "CheckResult": _check_result, "CheckResult (file unread)": _check_result_unread,
    "RangeMap": _range_map, "ModelResponse": _response,
    "SimResult (swing-up)": lambda: _sim(True), "SimResult (tracking)": lambda: _sim(False),
    "SmootherResult": _smoother, "CheckSummary": _check_summary,
}


@pytest.mark.parametrize("name", sorted(INSTANCES))
def test_the_three_methods_work_on_a_small_instance(name):
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    res = INSTANCES[name]()
    assert type(res).__name__ == name.split(" ")[0]
    d = res.to_dict()
    assert isinstance(d, dict) and d
    json.dumps(to_jsonable(d))                   # plain types once made JSON
    text = res.text()
    assert isinstance(text, str) and text.strip()
    fig = res.plot()
    assert isinstance(fig, Figure) and fig.axes
    plt.close(fig)
    # into axes the caller gives: the figure is theirs
    fig2, ax = plt.subplots()
    if name.startswith(("SimResult", "ModelResponse", "RangeMap")):
        plt.close(fig2)                          # these draw several panels
        n = {"SimResult (swing-up)": 3, "SimResult (tracking)": 2, "ModelResponse": 3,
             "RangeMap": 2}[name]
        fig2, ax = plt.subplots(n, 1)
    assert res.plot(ax=ax) is fig2
    plt.close(fig2)


def test_the_default_text_and_figure_show_every_scalar_of_to_dict():
    import matplotlib.pyplot as plt

    res = _nonexistence()                        # the protocol's defaults
    assert res.text() == "ok: False\nlam_min: -0.002\nreasons: [S is not positive definite]"
    assert scalar_entries(res.to_dict()) == [("ok", "False"), ("lam_min", "-0.002")]
    fig = res.plot()
    cells = [c.get_text().get_text() for c in fig.axes[0].tables[0].get_celld().values()]
    assert "lam_min" in cells and "-0.002" in cells
    plt.close(fig)


def test_long_series_print_as_their_length_and_range():
    assert dict_text({"t": np.arange(100) * 0.5}) == "t: 100 values in [0, 49.5]"
    assert dict_text({"nested": {"a": [1, 2]}, "empty": {}}) == "nested:\n  a: [1, 2]\nempty: {}"


def test_check_result_text_is_what_check_certificate_prints():
    res = _check_result()
    assert res.text() == (res.report() + "\nChecks run by the checker:\n"
                          "  [ok] P > 0: smallest eigenvalue 0.5\n"
                          "  [FAIL] Lyapunov inequality: largest bound -1")
    assert _check_result_unread().text() == _check_result_unread().report()
