"""One verdict that says one thing (issue 26): the headline agrees with the JSON, what
remains is described after what is named, the history is in one set of weights, and a
failure after the ranking never throws the ranking away."""

from __future__ import annotations

import importlib
import json

import numpy as np
import pytest

from workbench.commands import main
from workbench.ident.search.diagnose import DiagnoseIncomplete, diagnose
from workbench.ident.fitting.simulate import hidden_case
from tests.conftest import verdict_consistent

# the module (the package exports its function under the same name)
diagnose_mod = importlib.import_module("workbench.ident.search.diagnose")

@pytest.fixture(scope="module")
def coulomb_case():
    return hidden_case(["joint_coulomb"], 0, duration=8.0, seed=1)


def test_proposed_effect_is_what_remains_is_described_after(coulomb_case):
    meas, model, truth = coulomb_case
    d = diagnose(meas, model, candidates=["joint_coulomb", "angle_offset"], parameters=False)
    v = d.verdict
    verdict_consistent(v)
    assert v["proposed"] == ["joint_coulomb"] and v["outcome"] == "found"
    assert v["headline"].startswith("proposed joint_coulomb")
    # the model with the proposed effect leaves noise: nothing remains to name
    assert not v["unexplained"], v["reason"]
    assert v["remaining_after"] == "the model with joint_coulomb"
    assert v["remaining"]["alpha"]["ratio_to_noise"] < 1.5


def test_found_effect_history_in_one_set_of_weights(coulomb_case, capsys, tmp_path):
    meas, model, truth = coulomb_case
    d = diagnose(meas, model, auto=True, candidates=["joint_coulomb", "angle_offset"],
                 parameters=False)
    v = d.verdict
    verdict_consistent(v)
    assert v["missing"] == ["joint_coulomb"] and v["headline"] == "found joint_coulomb"
    # every step carries its error in the final weights; the table prints those only
    errs = [it["heldout_error_final_weights"] for it in d.iterations]
    assert errs[-1] < errs[0]
    table = d.history_table()
    for e in errs:
        assert f"{e:.4g}" in table
    assert "final weights" not in table.splitlines()[0]
    # the figure draws the same numbers
    from workbench.ident.plots import plot_history
    fig = plot_history(d)
    line = [ln for a in fig.axes for ln in a.get_lines() if ln.get_label() == "held-out error"]
    np.testing.assert_allclose(line[0].get_ydata(), errs)


def test_noise_only_run_says_nothing_is_missing():
    meas, model, truth = hidden_case([], None, duration=8.0, seed=11)
    d = diagnose(meas, model, auto=True, candidates=["joint_coulomb", "angle_offset"])
    verdict_consistent(d.verdict)
    assert d.verdict["outcome"] == "nothing_missing"


def test_a_failure_after_the_ranking_keeps_the_ranking(coulomb_case, monkeypatch, tmp_path,
                                                         capsys):
    meas, model, truth = coulomb_case

    def broken(self, *a, **k):
        raise OverflowError(34, "Numerical result out of range")

    monkeypatch.setattr(diagnose_mod._Loop, "result", broken)
    with pytest.raises(DiagnoseIncomplete, match="after 1 ranking") as info:
        diagnose(meas, model, candidates=["joint_coulomb"], parameters=False)
    part = info.value.partial
    assert part["status"] == "incomplete" and "OverflowError" in part["error"]
    assert part["rankings"][0][0]["effect"] == "joint_coulomb"
    # the command writes what was done and says it is a bug, exit 1
    csv = tmp_path / "run.csv"
    np.savetxt(csv, np.column_stack([meas.time, meas.u, meas.x, meas.alpha]), delimiter=",",
               header="t,u,x,alpha", comments="", fmt="%.10g")
    pf = model.save(tmp_path / "m.toml")
    rc = main(["diagnose", str(csv), "--params", str(pf), "--candidates", "joint_coulomb",
               "--no-parameters", "--no-progress", "--json", str(tmp_path / "d.json")])
    assert rc == 1
    j = json.loads((tmp_path / "d.json").read_text())
    assert j["status"] == "incomplete" and j["rankings"][0][0]["effect"] == "joint_coulomb"
    err = capsys.readouterr().err
    assert "internal error after the ranking" in err and "d.json" in err
