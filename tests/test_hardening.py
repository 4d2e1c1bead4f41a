"""Issue 12: bad and hostile inputs give one clean line and exit 2, never a traceback, never
an overwritten input, never an out-of-memory run, never a certificate that says more than
was proven."""

from __future__ import annotations

import copy
import json
import math
import re

import numpy as np
import pytest

from workbench.certify import certify, check_certificate
from workbench.certify.check import canonical_digest
from workbench.certify.lmi_kinds import NOT_VOUCHED
from workbench.commands import _join_negative_values, main
from workbench.errors import DataError, DomainError, InputTypeError, OptionError, ParameterError
from workbench.ident.data.measurements import from_arrays, load_measurement
from workbench.model.params import Parameters


# ----------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def cert_dict():
    cert = certify("observer", alpha_max=1.0, gamma=1.0, prove_limit=False)
    assert cert.ok
    return cert.to_dict()


@pytest.fixture()
def run_csv(tmp_path):
    """A small driven run (u, x, alpha) in a CSV file."""
    t = np.arange(0, 2.0, 1e-3)
    u = 0.2 * np.sin(3 * t)
    x = np.cumsum(u) * 1e-3
    alpha = 0.05 * np.sin(5 * t) + 0.01 * np.cos(11 * t)
    p = tmp_path / "run.csv"
    np.savetxt(p, np.column_stack([t, u, x, alpha]), delimiter=",", header="t,u,x,alpha",
               comments="", fmt="%.10g")
    return p


def _redigest(d):
    d["digest"] = canonical_digest(d)
    return d


# ----------------------------------------------------------------- 1. certificate words
@pytest.mark.parametrize("edit, match", [
    (lambda d: d.__setitem__("statement", d["statement"].replace("1.0000 rad", "1.5000 rad")),
     "statement is not the statement re-derived"),
    (lambda d: d.__setitem__("alpha_max_deg", 85.0), "alpha_max_deg"),
    (lambda d: d.__setitem__("decay_rate", 100.0), "decay_rate"),
    (lambda d: d["limit"].__setitem__("alpha_nonexistence", 1.5), "dual certificate"),
    (lambda d: d["limit"].__setitem__("gamma_nonexistence", 50.0), "dual certificate"),
    (lambda d: d["checks"][0].__setitem__("passed", False), "checks"),
    (lambda d: d["solver"].__setitem__("status", "infeasible"), "solver.status"),
    (lambda d: d["method"].__setitem__("cells", 4096), "method.cells"),
    (lambda d: d.__setitem__("margin", "x"), "margin must be a finite number"),
    (lambda d: d.__setitem__("margin", 1e3), "exceeds the verified"),
    (lambda d: d.__setitem__("params_digest", "0" * 64), "params_digest"),
    (lambda d: d.pop("params_digest"), "missing key"),
    (lambda d: d.__setitem__("cond_P", 1.0), "cond_P"),
    (lambda d: d.__setitem__("proven_for", "every rig"), "unknown key"),
    (lambda d: d.__setitem__("states", ["a", "b", "c", "d", "e"]), "states"),
    (lambda d: d["method"].__setitem__("description", "by inspection"), "description"),
])
def test_descriptive_edits_are_rejected_even_with_a_fresh_digest(cert_dict, edit, match):
    d = copy.deepcopy(cert_dict)
    edit(d)
    res = check_certificate(_redigest(d))
    assert not res.ok
    assert any(match in r for r in res.reasons), res.reasons


def test_valid_certificate_lists_what_was_verified(cert_dict):
    res = check_certificate(copy.deepcopy(cert_dict))
    assert res.ok, res.reasons
    text = res.report()
    assert "statement: re-derived" in text and "params_digest" in text
    assert res.params_digest == Parameters.default().digest()
    assert "a = 0.5" in text and "Not vouched for" in text
    assert len(res.not_vouched) == len(NOT_VOUCHED)


def test_not_vouched_fields_do_not_change_the_verdict(cert_dict):
    d = copy.deepcopy(cert_dict)
    d["timestamp"] = "1999-01-01T00:00:00+00:00"
    d["solver"]["solves"] = 12345
    d["checks"][0]["detail"] = "edited"
    res = check_certificate(_redigest(d))
    assert res.ok, res.reasons


def test_stored_dual_certificate_is_checked(cert_dict):
    from workbench.certify.engine import Engine
    from workbench.certify.family import system_family

    eng = Engine(system_family("observer", Parameters.default()), method="polytope")
    assert eng.nonexistence(1.0, 40.0)                # far above any decay rate
    proof = eng.proofs[(1.0, 40.0)]
    d = copy.deepcopy(cert_dict)
    d["limit"]["gamma_nonexistence"] = 40.0
    d["limit"]["gamma_nonexistence_proof"] = proof
    from workbench.certify.text import certified_statement

    d["statement"] = certified_statement("observer", "A_Ocl", d["alpha_max"], d["gamma"],
                                         d["margin"], d["P"], d["limit"],
                                         rate_of_design=abs(d["params"]["design"]["s_O"]),
                                         solver_status=d["solver"]["status"])
    res = check_certificate(_redigest(d))
    assert res.ok, res.reasons
    assert any("gamma_nonexistence" in v for v in res.verified)
    bad = copy.deepcopy(d)
    bad["limit"]["gamma_nonexistence_proof"]["Z"][0][0][0] = -1e6
    assert not check_certificate(_redigest(bad)).ok
    bad = copy.deepcopy(d)
    bad["limit"]["gamma_nonexistence"] = 39.0            # below the proof's gamma
    bad["statement"] = certified_statement("observer", "A_Ocl", d["alpha_max"], d["gamma"],
                                           d["margin"], d["P"], bad["limit"],
                                           rate_of_design=abs(d["params"]["design"]["s_O"]),
                                           solver_status=d["solver"]["status"])
    assert not check_certificate(_redigest(bad)).ok


def test_check_certificate_for_a_given_rig(cert_dict, tmp_path, capsys):
    f = tmp_path / "c.json"
    f.write_text(json.dumps(cert_dict))
    rig = Parameters.default().save(tmp_path / "rig.toml")
    other = Parameters.default().replace(a=0.4).save(tmp_path / "other.toml")
    assert main(["check-certificate", str(f), "--params", str(rig)]) == 0
    out = capsys.readouterr().out
    assert "VALID" in out and f"sha256 {Parameters.default().digest()}" in out
    assert main(["check-certificate", str(f), "--params", str(other)]) == 1
    out = capsys.readouterr().out
    assert "REJECTED" in out and "plant.a: certificate 0.5, given 0.4" in out


# ----------------------------------------------------------------- 2. memory
def test_resample_far_below_the_sample_interval_is_refused(run_csv):
    with pytest.raises(OptionError, match="below 1e-05 s"):
        load_measurement(run_csv, resample=1e-9)
    with pytest.raises(OptionError, match="leaves 1 sample"):
        load_measurement(run_csv, resample=10.0)
    with pytest.raises(OptionError, match="positive interval"):
        load_measurement(run_csv, resample=float("nan"))


def test_memory_estimate_refuses_before_allocating(run_csv, monkeypatch):
    monkeypatch.setenv("WORKBENCH_MEMORY_GB", "0.001")   # 1 MiB: 1048 rows to read
    with pytest.raises(DataError, match=r"rows.*of 4 field.*needs about .* GiB .*keep fewer rows"):
        load_measurement(run_csv)
    t = np.arange(500) * 4e-3
    with pytest.raises(DataError, match=r"resampled at 0.0001 s has 19960 samples.*--resample"):
        from_arrays(t, np.zeros(500), np.zeros(500), 3.0 + 0.1 * np.sin(t), resample=1e-4)


def test_cli_resample_1e_9_is_a_clean_error(run_csv, capsys):
    assert main(["diagnose", str(run_csv), "--resample", "1e-9", "--no-progress"]) == 2
    assert "--resample = 1e-09: expected a number in [1e-05, 10] s" in capsys.readouterr().err


# ----------------------------------------------------------------- 3. files overwritten
@pytest.mark.parametrize("argv", [
    ["diagnose", "{csv}", "--json", "{csv}"],
    ["gains", "--alpha", "0.3", "--params", "{rig}", "--json", "{rig}"],
    ["gains", "--alpha", "0.3", "--params", "{rig}", "--json", "{rig}", "--force"],
    ["params", "--params", "{rig}", "--write", "{rig}", "--force"],
    ["certify", "--alpha-max", "0.5", "--json", "{csv}"],
    ["reproduce", "--params", "{rig}", "--json", "{rig}"],
    ["verify", "--points", "11", "--json", "{csv}"],
    ["verify", "--points", "11", "--json", "{csv}", "--force"],
    ["verify", "--points", "11", "--json", "{rig}"],
])
def test_inputs_and_existing_files_are_never_overwritten(argv, run_csv, tmp_path, capsys):
    rig = Parameters.default().save(tmp_path / "rig.toml")
    before = {p: p.read_bytes() for p in (run_csv, rig)}
    args = [a.format(csv=run_csv, rig=rig) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert ("input of this command" in err or "exists; refusing" in err
            or "is a measurement file" in err), err
    assert {p: p.read_bytes() for p in before} == before


def test_out_folder_rule_staged_and_force(tmp_path, capsys):
    out = tmp_path / "plots"
    assert main(["verify", "--points", "11", "--plots", str(out)]) == 0
    first = sorted(p.name for p in out.iterdir())
    assert first and not any(n.startswith(".workbench-staging") for n in first)
    stamp = {p: p.stat().st_mtime_ns for p in out.iterdir()}
    capsys.readouterr()
    assert main(["verify", "--points", "11", "--plots", str(out)]) == 2
    err = capsys.readouterr().err
    assert "exist in" in err and "--force" in err
    assert {p: p.stat().st_mtime_ns for p in out.iterdir()} == stamp     # nothing touched
    assert sorted(p.name for p in out.iterdir()) == first                # no staging left
    assert main(["verify", "--points", "11", "--plots", str(out), "--force"]) == 0


def test_out_folder_that_is_a_file_and_unwritable_paths(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("keep")
    assert main(["verify", "--points", "11", "--plots", str(f)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert main(["gains", "--alpha", "0.3", "--json", str(f / "x.json")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert main(["gains", "--alpha", "0.3", "--json", "/proc/x.json"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1
    assert main(["gains", "--alpha", "0.3", "--json", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert f.read_text() == "keep"


# ----------------------------------------------------------------- 4. tracebacks
def test_unexpected_exception_is_a_short_please_report_line(monkeypatch, capsys):
    import workbench.design as design

    def boom(*a, **k):
        raise ZeroDivisionError("x")
    monkeypatch.setattr(design, "gains", boom)
    assert main(["gains", "--alpha", "0.1"]) == 1
    err = capsys.readouterr().err
    assert "internal error: ZeroDivisionError" in err and "please report" in err
    assert "Traceback" not in err


def test_ctrl_c_is_one_line_exit_130(monkeypatch, capsys):
    import workbench.design as design

    def interrupt(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(design, "gains", interrupt)
    assert main(["gains", "--alpha", "0.1"]) == 130
    assert "interrupted" in capsys.readouterr().err


@pytest.mark.parametrize("content, match", [
    (b"\xef\xbb\xbft,u,x,alpha\n" + b"".join(b"%g,0,0,%g\n" % (i * 1e-3, 3.0) for i in range(20)),
     None),
    (b"t,u,x,alpha\n0,\xff\xfe,0,0\n", "not UTF-8"),
    (b"\x00\x01\x02binary\x00", "binary"),
])
def test_csv_encodings(tmp_path, content, match):
    p = tmp_path / "f.csv"
    p.write_bytes(content)
    if match is None:
        assert load_measurement(p).n == 20                 # the BOM is not part of "t"
    else:
        with pytest.raises(DataError, match=match):
            load_measurement(p)


def test_tiny_sample_interval_is_refused(tmp_path):
    t = np.arange(100) * 1e-9
    with pytest.raises(DataError, match="sample interval 1e-09 s is below"):
        from_arrays(t, np.zeros(100), np.zeros(100), np.full(100, 3.0))


def test_mat_strings_and_complex_values(tmp_path):
    sio = pytest.importorskip("scipy.io")
    p = tmp_path / "r.mat"
    t = np.arange(50) * 1e-3
    sio.savemat(p, {"t": t, "name": "run one", "a": t + 1j, "b": np.full(50, 3.0)})
    with pytest.raises(DataError, match="text"):
        load_measurement(p, columns="t=t,alpha=name")
    with pytest.raises(DataError, match="complex values"):
        load_measurement(p, columns="t=t,alpha=a")
    assert load_measurement(p, columns="t=t,alpha=b").n == 50


def test_toml_not_utf8_and_folder(tmp_path):
    p = tmp_path / "rig.toml"
    p.write_bytes(b"[plant]\na = \xff\n")
    with pytest.raises(ParameterError, match="not UTF-8"):
        Parameters.load(p)
    with pytest.raises(ParameterError, match="is a folder"):
        Parameters.load(tmp_path)
    with pytest.raises(DataError, match="is a folder"):
        load_measurement(tmp_path)


# ----------------------------------------------------------------- 5. silent wrong results
@pytest.mark.parametrize("value", [1e300, 1e6, -1.0, math.inf])
def test_implausible_parameters(value):
    with pytest.raises(ParameterError, match="plant.a"):
        Parameters.default().replace(a=value)


def test_huge_integer_in_toml(tmp_path):
    p = tmp_path / "rig.toml"
    p.write_text("[plant]\na = " + "9" * 400 + "\n")
    with pytest.raises(ParameterError, match="plant.a"):
        Parameters.load(p)


@pytest.mark.parametrize("bad", [[True], True, 0.1 + 0.2j, [0.1, 1j], "0.3", [0.1, False]])
def test_gains_reject_non_angles(bad):
    from workbench.design import gains

    with pytest.raises(InputTypeError, match="alpha must be a number"):
        gains(bad)


def test_verify_options(capsys):
    assert main(["verify", "--tol", "-1"]) == 2
    assert "--tol = -1.0: expected a number in (0, 1)" in capsys.readouterr().err
    assert main(["verify", "--points", "100000000"]) == 2
    assert "--points = 100000000: expected an integer in [3, 20001]" in capsys.readouterr().err


def test_sanity_of_measurements():
    t = np.arange(3000) * 1e-3
    with pytest.raises(DataError, match="beyond any carriage velocity"):
        from_arrays(t, np.full(3000, 1e6), np.zeros(3000), np.full(3000, 3.0))
    with pytest.raises(DataError, match="u is 0 throughout while x moves"):
        from_arrays(t, np.zeros(3000), 0.1 * np.sin(t), np.full(3000, 3.0))
    with pytest.raises(DataError, match="measured from hanging"):
        from_arrays(t, np.zeros(3000), np.zeros(3000), 0.3 * np.cos(4.4 * t),
                    measured={"t": True, "u": False, "x": False, "alpha": True})


# ----------------------------------------------------------------- 6. misleading messages
def test_negative_values_without_equals(capsys):
    assert _join_negative_values(["gains", "--alpha", "-inf"]) == ["gains", "--alpha=-inf"]
    assert main(["gains", "--alpha", "-inf"]) == 2
    assert "not finite" in capsys.readouterr().err
    assert main(["gains", "--alpha", "-0.2"]) == 0
    assert _join_negative_values(["diagnose", "f", "--time-range", "-5:-1"])[-1] == \
        "--time-range=-5:-1"


def test_duplicate_add_and_nan_messages(run_csv, capsys):
    assert main(["diagnose", str(run_csv), "--add", "joint_coulomb", "joint_coulomb"]) == 2
    assert "more than once" in capsys.readouterr().err
    with pytest.raises(DomainError) as exc:
        from workbench.design import gains
        gains([0.1, float("nan")])
    assert "np.float64" not in str(exc.value)


def test_reproduce_where_every_tracking_run_diverged_exits_1(monkeypatch, tmp_path, capsys):
    from workbench.studies import experiment

    orig = experiment.track

    def diverged(*args, **kw):
        res = orig(*args, **kw)
        res.status, res.message, res.t_fail = "diverged", "diverged at t = 1.000 s: test", 1.0
        return res
    monkeypatch.setattr(experiment, "track", diverged)
    rc = main(["reproduce", "--out", str(tmp_path / "r"), "--n-train", "50", "--no-figures",
               "--no-integration-check"])
    assert rc == 1
    assert "every tracking run failed" in capsys.readouterr().out


def test_reproduce_on_a_truth_plant_the_design_fails_on_is_a_result_exit_1(tmp_path, capsys):
    from workbench.studies.experiment import DesignFailed

    prm = tmp_path / "d20.toml"
    prm.write_text("[effects.input_delay]\nd = 0.02\n")     # 20 ms dead time: swing-up diverges
    out = tmp_path / "r"
    rc = main(["reproduce", "--params", str(prm), "--out", str(out), "--n-train", "50",
               "--no-figures", "--no-integration-check", "--ablation-seeds", "0"])
    cap = capsys.readouterr()
    assert rc == 1, cap.err
    assert cap.err == "" and "negative result (exit 1)" in cap.out
    sm = json.loads((out / "reproduce.json").read_text())
    assert sm["status"] == "failed" and sm["failed_stage"] == "swingup"
    st = sm["stages"]
    assert st["swingup"]["status"] == "diverged" and "left the rail" in st["swingup"]["reason"]
    assert st["gp"]["status"] == st["tracking_gp"]["status"] == "skipped"
    assert {"tracking_none", "tracking_observer", "ablation"} <= set(st)
    assert all(v["status"] and v["reason"] for v in st.values())
    assert "FAILED at the swingup stage" in (out / "comparison.txt").read_text()
    assert sm["truth_effects"] == {"input_delay": {"d": 0.02}}
    # the library says why, as a DomainError (the report lists it as a failed stage)
    assert issubclass(DesignFailed, DomainError)


def test_messages_name_plain_numbers():
    t = np.arange(20) * 1e-3
    t[5] = t[4]
    with pytest.raises(DataError, match=r"t = 0.004 then 0.004\)") as exc:
        from_arrays(t, np.zeros(20), np.zeros(20), np.full(20, 3.0))
    assert "np.float64" not in str(exc.value)


# ----------------------------------------------------------------- robustness, montecarlo
UNC_TOML = "[uncertainty]\na = {normal = 0.01}\n"


@pytest.mark.parametrize("argv, match", [
    (["montecarlo", "--params", "{unc}", "--runs", "0"],
     r"--runs = 0: expected an integer in \[1, 100000\]"),
    (["montecarlo", "--params", "{unc}", "--runs", "-3"], "--runs = -3"),
    (["montecarlo", "--params", "{unc}", "--runs", "3", "--run", "3"],
     r"--run 3: expected a run index 0 <= I < --runs \(3\)"),
    (["montecarlo", "--params", "{unc}", "--run", "-1"], "--run = -1"),
    (["montecarlo", "--params", "{unc}", "--mode", "gp"], "--mode 'gp'"),
    (["montecarlo", "--params", "{unc}", "--workers", "0"], "--workers = 0"),
    (["montecarlo", "--params", "{unc}", "--scheduler", "localhost"], "scheduler = 'localhost'"),
    (["montecarlo", "--params", "{unc}", "--json", "{unc}"], "input of this command"),
    (["robustness", "--truth", "{missing}"], "does not exist"),
    (["robustness", "--truth", "{malformed}"], "is not valid TOML"),
    (["robustness", "--margins", "wind"], r"unknown margin\(s\) \['wind'\]"),
    (["robustness", "--modes", "gp,none"], r"modes \['gp', 'none'\]"),
    (["robustness", "--modes", ","], "--modes ','"),
    (["robustness", "--margins", ","], "--margins ','"),
    (["robustness", "--angles", "0,x"], "--angles = '0,x'"),
    (["robustness", "--angles", "nan"], "finite"),
    (["robustness", "--truth", "{unc}", "--json", "{unc}", "--force"], "input of this command"),
    (["robustness", "--out", "{afile}"], "is a file, not a folder"),
])
def test_robust_commands_refuse_bad_input_with_one_line(argv, match, tmp_path, capsys):
    unc = tmp_path / "unc.toml"
    unc.write_text(UNC_TOML)
    (tmp_path / "bad.toml").write_text("[plant\na =")
    (tmp_path / "afile").write_text("keep")
    args = [a.format(unc=unc, missing=tmp_path / "nope.toml", malformed=tmp_path / "bad.toml",
                     afile=tmp_path / "afile") for a in argv]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "out")]
    assert main(args + ["--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert re.search(match, err), err
    assert unc.read_text() == UNC_TOML and (tmp_path / "afile").read_text() == "keep"
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_montecarlo_unreachable_scheduler_is_exit_2_and_writes_nothing(monkeypatch, tmp_path,
                                                                       capsys):
    import workbench.parallel as par

    client = par._client
    monkeypatch.setattr(par, "_client", lambda w, s, timeout, dashboard=False: client(w, s, 1.0))
    unc = tmp_path / "unc.toml"
    unc.write_text(UNC_TOML)
    out = tmp_path / "m"
    assert main(["montecarlo", "--params", str(unc), "--runs", "2", "--scheduler",
                 "tcp://127.0.0.1:9", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'" in err and err.count("\n") == 1
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("argv, names", [
    (["montecarlo", "--params", "{unc}", "--runs", "2", "--no-swingup", "--chunk", "2"],
     ["montecarlo.json", "montecarlo.png", "runs.tsv"]),
    (["robustness", "--modes", "none", "--margins", "input_delay", "--angles", "0"],
     ["delay_margins.png", "robustness.json", "robustness.txt"]),
])
def test_robust_commands_follow_the_output_rule(argv, names, tmp_path, capsys):
    unc = tmp_path / "unc.toml"
    unc.write_text(UNC_TOML)
    out = tmp_path / "out"
    args = [a.format(unc=unc) for a in argv] + ["--out", str(out), "--no-progress"]
    assert main(args) == 0
    assert sorted(p.name for p in out.iterdir()) == names       # no staging folder left
    stamp = {p: p.stat().st_mtime_ns for p in out.iterdir()}
    capsys.readouterr()
    assert main(args) == 2                                      # refused before the run
    err = capsys.readouterr().err
    assert "exists; refusing" in err and "--force" in err and err.count("\n") == 1
    assert {p: p.stat().st_mtime_ns for p in out.iterdir()} == stamp
    j = tmp_path / "s.json"
    j.write_text("earlier")
    assert main(args + ["--json", str(j)]) == 2                 # a named --json that exists
    assert "exists; refusing" in capsys.readouterr().err and j.read_text() == "earlier"
    assert main(args + ["--force"]) == 0
    assert sorted(p.name for p in out.iterdir()) == names
    assert {p: p.stat().st_mtime_ns for p in out.iterdir()} != stamp


# ----------------------------------------------------------------- issue 30: one signal path
def _command_that(monkeypatch, body):
    """``workbench gains`` replaced by ``body(args)`` (the real argument checks stay)."""
    import workbench.commands.design as gcli

    monkeypatch.setattr(gcli, "run", body)
    from workbench.commands import build_parser

    real = build_parser

    def parser(argv=None):
        p = real(argv)
        sub = next(a for a in p._actions if a.dest == "command")
        sub.choices["gains"].set_defaults(func=body)
        return p
    monkeypatch.setattr("workbench.commands.build_parser", parser)


@pytest.mark.parametrize("signum, code, word", [(2, 130, "interrupted"),
                                                (15, 143, "terminated (SIGTERM)")])
def test_a_signal_removes_what_the_command_wrote(monkeypatch, tmp_path, capsys, signum, code,
                                                 word):
    import os
    import signal

    from workbench.commands.tools import staged
    from workbench.files import write_json

    keep = tmp_path / "keep.json"
    keep.write_text("earlier")

    def body(args):
        write_json(tmp_path / "a.json", {"x": 1})
        write_json(keep, {"x": 2})                       # --force: replaced, then restored
        with staged(tmp_path / "out", args) as st:
            write_json(st.path / "b.json", {})
        os.kill(os.getpid(), signum)                      # a signal in the middle of the work
        return 0
    _command_that(monkeypatch, body)
    assert main(["gains", "--alpha", "0", "--force"]) == code
    err = capsys.readouterr().err
    assert word in err and "removed the 2 file(s)" in err and "restored the 1" in err and "Traceback" not in err
    assert err.strip().count("\n") == 0
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["keep.json"]
    assert keep.read_text() == "earlier"
    assert signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None) or \
        signal.getsignal(signal.SIGTERM).__name__ != "_on_signal"    # handlers restored


def test_no_partial_output_is_said_only_when_true(monkeypatch, tmp_path, capsys):
    def body(args):
        raise KeyboardInterrupt
    _command_that(monkeypatch, body)
    assert main(["gains", "--alpha", "0"]) == 130
    assert "no partial output was written" in capsys.readouterr().err


def test_an_error_after_writing_removes_the_written_file_and_says_so(monkeypatch, tmp_path,
                                                                     capsys):
    from workbench.errors import OptionError
    from workbench.files import write_json

    def body(args):
        write_json(tmp_path / "a.json", {"x": 1})
        raise OptionError("late failure")
    _command_that(monkeypatch, body)
    assert main(["gains", "--alpha", "0"]) == 2
    err = capsys.readouterr().err
    assert "late failure" in err and "removed the 1 file(s)" in err and "a.json" in err
    assert not (tmp_path / "a.json").exists()


def test_a_file_created_meanwhile_by_another_run_is_not_replaced(monkeypatch, tmp_path, capsys):
    from workbench.files import write_json

    target = tmp_path / "same.json"

    def body(args):
        target.write_text("the other run")               # the other run finished first
        write_json(target, {"x": 1})
        return 0
    _command_that(monkeypatch, body)
    assert main(["gains", "--alpha", "0"]) == 2
    assert "another run" in capsys.readouterr().err
    assert target.read_text() == "the other run"
    assert [p.name for p in tmp_path.iterdir()] == ["same.json"]     # no temporary file left


def test_only_regular_files_are_replaced(tmp_path, capsys):
    import os

    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    assert main(["gains", "--alpha", "0.3", "--json", str(fifo), "--force"]) == 2
    err = capsys.readouterr().err
    assert "FIFO" in err and "not a regular file" in err
    assert main(["gains", "--alpha", "0.3", "--json", "/dev/null", "--force"]) == 2
    assert "character device" in capsys.readouterr().err
    link = tmp_path / "link.json"
    link.symlink_to(tmp_path / "elsewhere.json")
    assert main(["gains", "--alpha", "0.3", "--json", str(link), "--force"]) == 2
    assert "symbolic link" in capsys.readouterr().err
    assert os.path.islink(link) and not (tmp_path / "elsewhere.json").exists()
    from workbench.errors import OutputExistsError
    from workbench.files import write_json

    with pytest.raises(OutputExistsError, match="FIFO"):
        write_json(fifo, {})                               # the library refuses too


def test_traceback_switch_is_parsed(monkeypatch, capsys):
    import workbench.design as design

    def boom(*a, **k):
        raise ZeroDivisionError("x")
    monkeypatch.setattr(design, "gains", boom)
    monkeypatch.setenv("WORKBENCH_TRACEBACK", "0")
    assert main(["gains", "--alpha", "0.1"]) == 1
    assert "Traceback" not in capsys.readouterr().err
    monkeypatch.setenv("WORKBENCH_TRACEBACK", "1")
    assert main(["gains", "--alpha", "0.1"]) == 1
    assert "Traceback" in capsys.readouterr().err


# ----------------------------------------------------------------- issue 30: documented ranges
@pytest.mark.parametrize("argv, match", [
    (["gains", "--alpha", "0.1", "--params", ""], r"--params = '': expected a value"),
    (["sweep", "--dims", ""], r"--dims = '': expected a value"),
    (["diagnose", "", "--no-progress"], r"DATA = '': expected a value"),
    (["diagnose", "x.csv", "--add", ""], r"--add = \[''\]: expected a value|--add = '': expected"),
    (["audit", "--seed", "-1"], r"--seed = -1: expected an integer in \[0, 2\*\*63 - 1\]"),
    (["report", "--seed", "-1"], r"--seed = -1: expected an integer in \[0, 2\*\*63 - 1\]"),
    (["verify", "--points", "1000000"], r"--points = 1000000: expected an integer in \[3, 20001\]"),
    (["certify", "--cells", "10000000"], r"--cells = 10000000: expected an integer in \[1, 4096\]"),
    (["certify", "--alpha-max", "2"], r"--alpha-max = 2.0: expected a number in \(0, pi/2\) rad"),
    (["certify", "--kappa", "1"], r"--kappa = 1.0: expected a number in \(1, 1e\+12\]"),
    (["reproduce", "--n-train", "1000000000"],
     r"--n-train = 1000000000: expected an integer in \[3, 5000\]"),
    (["diagnose", "x.csv", "--memory-gb", "1e300"],
     r"--memory-gb = 1e\+300: expected a number in \[0.001, 4096\] GiB"),
    (["diagnose", "x.csv", "--horizon", "1000000000"], r"integer k in \[1, 10000000\]"),
    (["diagnose", "x.csv", "--jobs", "0"], r"--jobs = 0: expected an integer in \[1, 256\]"),
])
def test_options_outside_their_documented_range_are_refused_first(argv, match, capsys, tmp_path,
                                                                  monkeypatch):
    monkeypatch.chdir(tmp_path)            # x.csv does not exist: the range is checked first
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(match, err), err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name, value, match", [
    ("WORKBENCH_MEMORY_GB", "1e300", r"WORKBENCH_MEMORY_GB = '1e300'; expected a number of GiB"),
    ("WORKBENCH_MEMORY_GB", "", r"WORKBENCH_MEMORY_GB = ''; expected a number of GiB"),
    ("WORKBENCH_TRACEBACK", "yes", r"WORKBENCH_TRACEBACK = 'yes'; expected 0 or 1"),
    ("WORKBENCH_JIT", "", r"WORKBENCH_JIT = ''; expected 0 or 1"),
    ("WORKBENCH_CACHE", "", r"WORKBENCH_CACHE = ''; expected a folder"),
])
def test_environment_values_are_checked_before_any_work(name, value, match, monkeypatch, capsys):
    monkeypatch.setenv(name, value)
    assert main(["params"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(match, err), err


def test_horizon_longer_than_the_run_is_refused(run_csv, capsys):
    assert main(["diagnose", str(run_csv), "--horizon", "100000", "--no-progress"]) == 2
    assert "--horizon 100000: longer than the run (2000 samples)" in capsys.readouterr().err


@pytest.mark.parametrize("table, match", [
    ("a = {normal = 1e300}", r"normal spread 1e\+300 is wider than the admissible range of a"),
    ("a = {uniform = [0.4, 1e300]}", r"leaves the admissible range of a"),
])
def test_uncertainty_spread_beyond_the_plausible_range_is_refused(tmp_path, table, match):
    p = tmp_path / "u.toml"
    p.write_text(f"[uncertainty]\n{table}\n")
    with pytest.raises(ParameterError, match=match):
        Parameters.load(p)


def test_every_range_is_documented():
    from pathlib import Path

    from workbench.commands.options import ENVIRONMENT, OPTION_RANGES

    page = (Path(__file__).resolve().parents[1] / "docs" / "limits.md").read_text()
    for (cmd, opt), rng in OPTION_RANGES.items():
        assert f"| `{cmd}` | `{opt}` | {rng.text()} |" in page, (cmd, opt, rng.text())
    for name in ENVIRONMENT:
        assert f"`{name}`" in page


# ----------------------------------------------------------------- issue 30: every input's cost
@pytest.mark.parametrize("text, match", [
    ("[plant]\n" + ".".join(["k"] * 50_000) + " = 1\n", "dotted key of more than 32 parts"),
    ("x = " + "[" * 20_000 + "]" * 20_000 + "\n", "nested more than 32 deep"),
    ("[" + ".".join(["a"] * 40) + "]\n", "dotted key of more than 32 parts"),
    ("t = {" + "a." * 40 + "b = 1}\n", "dotted key of more than 32 parts"),
    ("# " + "x" * (2 ** 20) + "\n", "more than the 1048576 bytes"),
])
def test_toml_shape_is_checked_before_parsing(tmp_path, text, match):
    p = tmp_path / "hostile.toml"
    p.write_text(text)
    with pytest.raises(ParameterError, match=match):
        Parameters.load(p)


def test_toml_shape_check_accepts_what_parameter_files_hold(tmp_path):
    from workbench.validate import check_toml_text
    for text in ('[plant]\na = 0.5  # x.y.z\n', '[effects.joint_coulomb]\nF_c = 1.5\n',
                 'x = [1.5, [2.5, {a.b = 3.5}]]\n', 's = "a.b.c.d.e"\n', "m = '''\n[[[.\n'''\n",
                 '[[a.b]]\nc.d = 1.0\n', 'x = [\n 1.5,\n 2.5,\n]\ny.z = 1\n'):
        check_toml_text(text, "f")
    p = Parameters.default().replace(a=0.4).save(tmp_path / "rig.toml")
    assert Parameters.load(p).plant["a"] == 0.4


@pytest.mark.parametrize("content, rows, columns, longest", [
    (b"t,u\n1,2\n3,4\n", 2, 2, 3), (b"t,u\n1,2\n3,4", 2, 2, 3), (b"t,u\r\n1,2\r\n3,4\r\n", 2, 2, 3),
    (b"t,u\r1,2\r3,4\r", 2, 2, 3), (b"t,u", 0, 2, 3), (b"", 0, 1, 0),
    (b"t,u,x\n" + b"1,2,3\n" * 10, 10, 3, 5), (b"a" * 70 + b"\n0\n", 1, 1, 70),
])
def test_text_scan_counts_every_line_ending(tmp_path, content, rows, columns, longest):
    from workbench.ident.data.measurements import scan_text
    p = tmp_path / "s.csv"
    p.write_bytes(content)
    for chunk in (1, 2, 3, 2 ** 20):     # line ends split across reads
        s = scan_text(p, chunk=chunk)
        assert (s.rows, s.columns, s.longest) == (rows, columns, longest), chunk


@pytest.mark.parametrize("make", [
    lambda: b"t,u,x,alpha" + b" " * 70_000 + b"\n" + b"0,0,0,0\n" * 40_000,   # long first line
    lambda: b"t,u,x,alpha\r" + b"0,0,0,0\r" * 40_000,                         # CR only
])
def test_csv_rows_counted_before_reading(tmp_path, monkeypatch, make):
    p = tmp_path / "big.csv"
    p.write_bytes(make())
    monkeypatch.setenv("WORKBENCH_MEMORY_GB", "0.005")     # 5 MiB: about 21,000 rows
    with pytest.raises(DataError, match=r"rows \(counted until the estimate passed the "
                                        r"budget\) of 4 field"):
        load_measurement(p)


def test_wide_header_is_checked_in_linear_time(tmp_path):
    import time
    names = [f"c{i}" for i in range(200_000)]
    p = tmp_path / "wide.csv"
    p.write_text(",".join(["t", "u", "x", "alpha", *names, "c7"]) + "\n")
    t0 = time.perf_counter()
    with pytest.raises(DataError, match=r"duplicated column\(s\) \['c7'\] in the header of "
                                        r"200005 columns"):
        load_measurement(p)
    assert time.perf_counter() - t0 < 5.0      # quadratic took minutes


def test_huge_time_steps_are_refused(tmp_path):
    t = np.arange(100) * 1e300
    with pytest.raises(DataError, match="sample interval 1e\\+300 s is above 10 s"):
        from_arrays(t, np.zeros(100), np.zeros(100), 3.0 + 0.01 * np.sin(np.arange(100)))


def test_mat_sizes_come_from_the_headers_before_loading(tmp_path, monkeypatch):
    import scipy.io as sio
    from workbench.ident.data.measurements import scan_mat
    t = np.arange(0, 3.0, 1e-3)
    alpha = np.pi + 0.02 * np.sin(5 * t)
    p = tmp_path / "zeros.mat"
    sio.savemat(p, {"t": t, "alpha": alpha, "z": np.zeros(2_000_000),
                    "S": {"time": t, "z": np.zeros(2_000_000)}}, do_compression=True)
    assert p.stat().st_size < 100_000                     # 32 MB of zeros, compressed
    found = {v.name: v for v in scan_mat(p, count=["S"])}
    assert found["z"].shape == (1, 2_000_000) and found["z"].cls == "double"
    assert found["S"].cls == "struct" and found["S"].content > 16_000_000
    assert found["z"].content is None                     # not decompressed
    monkeypatch.setenv("WORKBENCH_MEMORY_GB", "0.03")     # 31 MiB
    with pytest.raises(DataError, match=r"longest has 2000000 samples\) needs about"):
        load_measurement(p, columns="t=t,alpha=z")
    with pytest.raises(DataError, match=r"mapped variables needs about"):
        load_measurement(p, columns="t=S.time,alpha=S.z")
    with pytest.raises(DataError, match=r"variables in the file: \['S', 'alpha', 't', 'z'\]"):
        load_measurement(p)
    m = load_measurement(p, columns="t=t,alpha=alpha")    # z is not loaded
    assert m.n == t.size


# ----------------------------------------------------------------- issue 30: certificate words
def _restate(d):
    """Re-derive the statement from the (edited) values, as a forger would, and re-digest."""
    from workbench.certify.text import certified_statement, design_rate
    d["statement"] = certified_statement(
        d["system"], d["matrix"], d["alpha_max"], d["gamma"], d["margin"], np.array(d["P"]),
        d["limit"], rate_of_design=design_rate(d["system"], d["params"]["design"]),
        solver_status=d["solver"]["status"])
    return _redigest(d)


@pytest.mark.parametrize("text_edit, match", [
    (lambda t: t.replace('"alpha_max": ', '"alpha_max": 1.2, "alpha_max": ', 1), "appears twice"),
    (lambda t: t.replace('"statement": ', '"statement": "|alpha| <= 1.5 rad", "statement": ', 1),
     "appears twice"),
    (lambda t: t.replace('"gamma": 1.0', '"gamma": ' + "1" + "0" * 400, 1), "has 401 digits"),
    (lambda t: t.replace('"gamma": 1.0', '"gamma": 1e400', 1), "out of the floating-point"),
    (lambda t: t.replace('"gamma": 1.0', '"gamma": NaN', 1), "NaN and infinities"),
])
def test_certificate_text_is_parsed_strictly(cert_dict, tmp_path, text_edit, match):
    text = json.dumps(cert_dict)
    bad = text_edit(text)
    assert bad != text
    p = tmp_path / "c.json"
    p.write_text(bad)
    res = check_certificate(p)
    assert not res.ok and match in res.reasons[0], res.reasons


@pytest.mark.parametrize("edit", [
    lambda d: d.__setitem__("alpha_max", 10 ** 400),
    lambda d: d.__setitem__("gamma", 10 ** 400),
    lambda d: d["P"][0].__setitem__(0, 10 ** 400),
    lambda d: d["method"]["grid"].__setitem__(-1, 10 ** 400),
])
def test_huge_integers_in_a_mapping_are_rejected_not_raised(cert_dict, edit):
    d = copy.deepcopy(cert_dict)
    edit(d)
    res = check_certificate(d)           # no OverflowError
    assert not res.ok


def test_limit_words_are_bound_to_the_verified_values(cert_dict):
    from workbench.certify.lmi_kinds import DOMAIN_SLACK
    base = copy.deepcopy(cert_dict)
    assert check_certificate(_restate(copy.deepcopy(base))).ok
    d = copy.deepcopy(base)
    d["limit"]["limited_by"] = "domain"
    res = check_certificate(_restate(d))
    assert not res.ok and any("short of the domain's end" in r for r in res.reasons)
    d = copy.deepcopy(base)
    d["limit"]["kappa"] = d["solver"]["kappa"] = 1e9
    d["limit"]["limited_by"] = "kappa"
    res = check_certificate(_restate(d))
    assert not res.ok and any("far below kappa" in r for r in res.reasons), res.reasons
    d = copy.deepcopy(base)
    d["limit"]["kappa"] = 1e9                  # the search's record says otherwise
    res = check_certificate(_restate(d))
    assert not res.ok and any("solver.kappa" in r for r in res.reasons)
    d = copy.deepcopy(base)
    d["limit"]["kappa"] = d["solver"]["kappa"] = 10.0
    res = check_certificate(_restate(d))
    assert not res.ok and any("is below cond(D P D)" in r for r in res.reasons)
    d = copy.deepcopy(base)
    d["limit"]["limited_by"] = "conditioning"
    assert not check_certificate(_restate(d)).ok
    assert DOMAIN_SLACK < 0.05


def test_a_domain_claim_contradicted_by_the_dual_proof_is_rejected():
    from workbench.certify.proofs import verify_nonexistence  # noqa: F401  (the proof's checker)
    cert = certify("observer", maximize=True, kappa=10.0, prove_limit=False)
    d = cert.to_dict()
    assert d["limit"]["limited_by"] == "domain" and check_certificate(copy.deepcopy(d)).ok
    d["limit"]["alpha_nonexistence"] = 1.2
    res = check_certificate(_restate(d))
    assert not res.ok and any("contradicts limit.alpha_nonexistence" in r for r in res.reasons)


def test_a_grid_beyond_the_checker_limit_is_refused_before_checking(cert_dict):
    from workbench.certify.lmi_kinds import MAX_CHECK_CELLS
    d = copy.deepcopy(cert_dict)
    d["method"]["grid"] = np.linspace(0, d["alpha_max"], MAX_CHECK_CELLS + 2).tolist()
    res = check_certificate(_redigest(d))
    assert not res.ok and "more than the 65536 the checker takes" in res.reasons[0]


def test_a_rig_with_an_uncertainty_table_certifies_and_checks(tmp_path):
    p = tmp_path / "unc.toml"
    p.write_text("[uncertainty]\na = {normal = 0.01}\n")
    rig = Parameters.load(p)
    assert rig.uncertainty and rig.digest() != rig.digest(uncertainty=False)
    cert = certify("observer", rig, alpha_max=1.0, gamma=1.0, prove_limit=False)
    d = cert.to_dict()
    assert d["params_digest"] == Parameters.default().digest()
    res = check_certificate(d, params=rig)
    assert res.ok, res.reasons
    assert any("[uncertainty] table" in v for v in res.verified)
    assert check_certificate(d, params=Parameters.default()).ok
    assert not check_certificate(d, params=Parameters.default().replace(a=0.4)).ok


def test_report_refuses_bad_data_before_its_stages(tmp_path, capsys):
    t = np.arange(0, 3.0, 1e-3)
    alpha = 0.02 * np.sin(5 * t)
    alpha[1500] = np.nan
    p = tmp_path / "nan.csv"
    np.savetxt(p, np.column_stack([t, 0.2 * np.sin(2 * t), 0 * t, alpha]), delimiter=",",
               header="t,u,x,alpha", comments="", fmt="%.9g")
    assert main(["report", "--data", str(p), "--out", str(tmp_path / "r.pdf")]) == 2
    err = capsys.readouterr().err
    assert "alpha has 1 NaN/inf value(s), the first at sample 1500" in err
    assert not (tmp_path / "r.pdf").exists()


@pytest.mark.parametrize("damage", [
    lambda b: b[:128] + bytes(range(256)) * 2,                         # garbage elements
    lambda b: b[: len(b) // 2],                                        # cut short
    lambda b: b[:128] + bytes([15, 0, 0, 0, 255, 255, 255, 255]) + b[136:],   # a tag's size lies
])
def test_a_damaged_mat_file_is_a_data_error(tmp_path, damage):
    import scipy.io as sio
    p = tmp_path / "ok.mat"
    sio.savemat(p, {"t": np.arange(100.0)}, do_compression=True)
    bad = tmp_path / "bad.mat"
    bad.write_bytes(damage(p.read_bytes()))
    with pytest.raises(DataError, match="bad.mat"):
        load_measurement(bad, columns="t=t,alpha=t")
