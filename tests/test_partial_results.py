"""A failed task keeps the finished runs (sweep, Monte Carlo): written, exit 1, named."""

from __future__ import annotations

import json
import tomllib

import numpy as np

from workbench.errors import DomainError
from workbench.model.params import Parameters

UNC = "[uncertainty]\na = {normal = 0.01}\n"


def test_sweep_keeps_the_runs_of_the_tasks_that_finished(monkeypatch):
    import importlib

    sw = importlib.import_module("workbench.studies.sweep")  # the package exports sweep()
    real, calls = sw.run_specs, []

    def first_fails(task):
        calls.append(1)
        if len(calls) == 1:          # the first swing-up task (seed 0)
            raise DomainError("simulated task failure")
        return real(task)

    monkeypatch.setattr(sw, "run_specs", first_fails)
    res = sw.sweep(Parameters.default(), n_seeds=2, dims={"speed": (1.0,)},
                   swingup_duration=1.0, progress=False, batch=1)
    assert res.failed_tasks == [{"stage": "sweep swing-ups", "task": 0, "runs": 1,
                                 "error": "DomainError: simulated task failure"}]
    row, other = res.rows
    assert other["swingup_status"] == "no_handover"       # seed 1's swing-up is kept
    assert row["swingup_status"] == "task_failed"
    assert "swing-up task failed: DomainError: simulated task failure" in row["status"]
    assert np.isfinite(row["max_observer"]) and np.isfinite(row["max_none"])
    assert np.isnan(row["max_gp"])
    assert res.to_dict()["failed_tasks"] == res.failed_tasks


def test_montecarlo_writes_the_finished_runs_and_exits_1_naming_the_failed_task(
        tmp_path, capsys, monkeypatch):
    import importlib

    mc = importlib.import_module("workbench.robust.montecarlo")
    from workbench.commands import main

    real = mc.run_chunk

    def chunk_0_fails(task):
        # the study's task 0 (the nominal run that sets the tolerance runs index 0 too)
        if 0 in task["indices"] and not task.get("nominal"):
            raise DomainError("simulated task failure")
        return real(task)

    monkeypatch.setattr(mc, "run_chunk", chunk_0_fails)
    f = tmp_path / "unc.toml"
    f.write_text(UNC)
    out = tmp_path / "m"
    assert main(["montecarlo", "--params", str(f), "--runs", "4", "--chunk", "2",
                 "--no-swingup", "--out", str(out), "--no-progress"]) == 1
    sm = json.loads((out / "montecarlo.json").read_text())
    assert sm["runs_completed"] == 2
    assert sm["failed_tasks"] == {"0": {"runs": [0, 1],
                                        "error": "DomainError: simulated task failure"}}
    assert (out / "runs.tsv").read_text().count("\n") == 3     # header + runs 2, 3
    assert "FAILED task 0 (runs 0-1): DomainError: simulated task failure" in \
        capsys.readouterr().out
    assert Parameters.from_mapping(tomllib.loads(UNC)).uncertainty


def test_certify_map_writes_the_finished_map_and_exits_1(tmp_path, monkeypatch, capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "analyses" / "certify_map.py"
    spec = importlib.util.spec_from_file_location("certify_map_under_test", path)
    cm = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cm)
    real = cm.map_task

    def observer_fails(task):
        if task["system"] == "observer":
            raise DomainError("simulated task failure")
        return real(task)

    monkeypatch.setattr(cm, "map_task", observer_fails)
    monkeypatch.setattr("sys.argv", ["certify_map.py"])
    assert cm.main(["--s-R", "-2", "--s-O", "-10", "--out", str(tmp_path)]) == 1
    data = json.loads((tmp_path / "certify_map.json").read_text())
    assert [m["system"] for m in data["maps"]] == ["controller"]
    assert data["failed_tasks"] == [{"task": 1, "system": "observer", "parameter": "s_O",
                                     "values": [-10.0],
                                     "error": "DomainError: simulated task failure"}]
    assert "FAILED task 1 (observer, s_O = [-10.0])" in capsys.readouterr().out


def test_sweep_cli_writes_the_finished_runs_and_exits_1(tmp_path, monkeypatch, capsys):
    import importlib

    from workbench.commands import main

    sw = importlib.import_module("workbench.studies.sweep")
    real = sw.run_specs

    def swingups_fail(task):
        if task["specs"][0]["s0"][0] < -3.0:      # the swing-ups start hanging (alpha = -pi)
            raise DomainError("simulated task failure")
        return real(task)

    monkeypatch.setattr(sw, "run_specs", swingups_fail)
    out = tmp_path / "s"
    assert main(["sweep", "--dims", "speed", "--seeds", "1", "--out", str(out),
                 "--no-progress"]) == 1
    data = json.loads((out / "sweep.json").read_text())
    assert data["failed_tasks"][0]["stage"] == "sweep swing-ups"
    assert all(np.isfinite(r["max_observer"]) for r in data["rows"])
    assert "FAILED sweep swing-ups task 0" in capsys.readouterr().out


def test_write_study_writes_both_files_whole(tmp_path):
    from workbench.files import write_study

    md, js = write_study(tmp_path / "sub" / "study-1.5", "| a |", {"rows": [1.5]})
    # the stem's dot is not taken for a suffix
    assert md.name == "study-1.5.md" and js.name == "study-1.5.json"
    assert md.read_text() == "| a |\n" and json.loads(js.read_text()) == {"rows": [1.5]}
    assert sorted(p.name for p in md.parent.iterdir()) == ["study-1.5.json", "study-1.5.md"]
    # a NaN is written as null (to_jsonable), never as the invalid JSON token NaN
    _, js = write_study(tmp_path / "nan", "x", {"v": float("nan")})
    assert json.loads(js.read_text()) == {"v": None}
