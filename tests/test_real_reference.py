"""The independent reference analysis of the real logs (analyses/real_reference.py) and the
table of the workbench's verdicts against it (analyses/real_verdicts.py): the reference
recovers a known Coulomb friction from a synthetic free swing recorded like the real
ones, refuses bad input clearly, and the verdict reader reads both JSON layouts."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
AUTHORS = ROOT / "workbench" / "data" / "multiarm_freeswing_authors.toml"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "analyses" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod          # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


ref = _load("real_reference")
verdicts = _load("real_verdicts")
gen_trust = importlib.util.module_from_spec(
    spec := importlib.util.spec_from_file_location("gen_trust", ROOT / "docs" / "gen_trust.py"))
spec.loader.exec_module(gen_trust)


@pytest.fixture(scope="module")
def swing():
    """3 s of a synthetic swing held for 0.15 s, w2 = 120, beta = 0.3, mu = 1.5."""
    return ref.synthetic_swing(seed=7, duration=3.0, hold=0.15)


def test_synthetic_swing_is_recorded_like_the_rotary_logs(swing):
    q = ref.quantum(swing.alpha)
    # a 4000-count encoder printed on a 0.01 deg grid: steps of 0.09 or 0.10 deg
    np.testing.assert_allclose(q, np.deg2rad(0.09), rtol=1e-9)
    assert np.all(swing.alpha[swing.t < 0.15] == swing.alpha[0])


def test_motion_onset_and_end(swing):
    st = ref.motion_onset(swing.t, swing.alpha)
    np.testing.assert_allclose(st["motion_onset"], 0.15, atol=0.01)
    end = ref.find_end(swing.t, swing.alpha)
    assert end["rest_angle"] is None and end["t_end_motion"] == swing.t[-1]
    # a swing that stops: the end of the motion is the last change of the reading
    y = np.concatenate([swing.alpha, np.full(2000, swing.alpha[-1])])
    t = np.arange(y.size) * 1e-3
    end = ref.find_end(t, y)
    np.testing.assert_allclose(end["t_end_motion"], swing.t[-1], atol=0.05)
    np.testing.assert_allclose(end["rest_s"], 2.0, atol=0.05)


def test_free_start_is_the_release(swing):
    au = {"w2": 118.0, "beta": 0.4}
    end = ref.find_end(swing.t, swing.alpha)
    fs = ref.free_start(swing.t, swing.alpha, au, 0.15, end)
    np.testing.assert_allclose(fs["free_start"], 0.15, atol=0.02)
    assert fs["t_check"] == pytest.approx(0.65) and fs["rms_check_fit"] < 1e-3


def test_energy_regression_finds_the_coulomb_friction(swing):
    sl = swing.t >= 0.15
    en = ref.energy_regression(swing.t[sl], swing.alpha[sl], np.pi + 0.002, 120.0)
    c = en["coef_levels"]
    np.testing.assert_allclose(c["mu"], 1.5, rtol=0.08)
    np.testing.assert_allclose(c["beta"], 0.3, atol=0.06)
    assert en["significant"] == ["viscous", "coulomb"]
    assert en["p_levels"]["coulomb"] < 1e-6 and en["p_levels"]["quadratic"] > 0.01


def test_ode_fit_recovers_w2_and_the_friction_laws(swing):
    sl = swing.t >= 0.15
    t, y = swing.t[sl], swing.alpha[sl]
    w2a = 118.0          # a given value 1.7 % off, as on the real rotary logs
    p = ref.base_fit(t, y, w2a, 0.4)
    m = ref.Model(True, False, True)
    start = ref._embed(ref.Model(False, False, False), p, m, w2a,
                       {"mu": 1.0, "log_eps": math.log(0.02)})
    fit, _ = ref.fit_model(m, t, y, w2a, start)
    assert fit.converged
    np.testing.assert_allclose(fit.value("w2"), 120.0, rtol=2e-3)
    np.testing.assert_allclose(fit.value("mu"), 1.5, rtol=0.05)
    np.testing.assert_allclose(fit.value("beta"), 0.3, atol=0.03)
    np.testing.assert_allclose(fit.value("c"), np.pi + 0.002, atol=5e-4)
    # the encoder's resolution is the residual: q / sqrt(12) = 4.5e-4 rad
    assert fit.rms < 1e-3
    lo, hi = fit.ci95_ar1["w2"]
    assert lo < 120.0 < hi and not lo < w2a < hi
    # the viscous model with w2 fixed at the given value fits far worse
    fv, _ = ref.fit_model(ref.Model(False, False, False), t, y, w2a, p)
    assert fv.rms > 10 * fit.rms and fv.bic > fit.bic


def test_simulate_jacobian_matches_finite_differences(swing, monkeypatch):
    # tight tolerances so that the finite differences are not integration noise
    monkeypatch.setattr(ref, "RTOL", 1e-10)
    monkeypatch.setattr(ref, "ATOL", 1e-12)
    t = swing.t[200:900]
    m = ref.Model(True, True, True)
    p = np.array([-1.5, 0.5, np.pi, 119.0, 0.3, 1.2, math.log(0.5), 0.01])
    _, J = ref.simulate(m, p, t, 118.0)
    for j in range(p.size):
        h = 1e-4 * max(1.0, abs(p[j])) * np.eye(p.size)[j]
        yp, _ = ref.simulate(m, p + h, t, 118.0, sens=False)
        ym, _ = ref.simulate(m, p - h, t, 118.0, sens=False)
        np.testing.assert_allclose(J[:, j], (yp - ym) / (2 * h[j]),
                                   atol=2e-3 * np.abs(J[:, j]).max() + 1e-9)


def test_a_bad_path_is_refused_clearly(tmp_path, capsys):
    out = tmp_path / "o.json"
    with pytest.raises(SystemExit) as e:
        ref.main(["--file", str(tmp_path / "nope.csv"), "--params", str(AUTHORS),
                  "--out", str(out)])
    assert e.value.code == 2
    assert "nope.csv' does not exist or is not a file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        ref.main(["--data", str(tmp_path / "none"), "--out", str(out)])
    assert "is not a folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        ref.main(["--logs", "rip_free_09", "--data", str(tmp_path), "--out", str(out)])
    assert "expected one of" in capsys.readouterr().err
    assert not out.exists()


def test_bad_files_and_parameters_are_refused(tmp_path):
    p = tmp_path / "log.csv"
    p.write_text("time,angle\n" + "".join(f"{i / 1000},{3.1}\n" for i in range(300)))
    with pytest.raises(ref.ReferenceError, match="no column 't'"):
        ref.read_log(p, "t=t,alpha=alpha")
    with pytest.raises(ref.ReferenceError, match="expected NAME=SOURCE"):
        ref.read_log(p, "time")
    q = tmp_path / "short.csv"
    q.write_text("t,alpha\n0,3\n0.001,3\n")
    with pytest.raises(ref.ReferenceError, match="at least 200"):
        ref.read_log(q, "t=t,alpha=alpha")
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant]\ng = 9.81\n")
    with pytest.raises(ref.ReferenceError, match=r"expected \[plant\] g, a, m"):
        ref.read_authors(bad)
    au = ref.read_authors(AUTHORS)
    np.testing.assert_allclose(au["w2"], 9.81 / au["a"])


def test_parts_merge_only_from_one_clean_commit(tmp_path):
    def part(name, commit, dirty=False, log="a"):
        p = tmp_path / f"{name}.json"
        p.write_text(ref.dumps({"study": "real_reference", "command": "python x", "seed": 1,
                                "commits": {commit: 1}, "wall_s": 2.0,
                                "settings": {"commit": commit, "dirty": dirty},
                                "logs": [{"name": log}]}))
        return p
    m = ref.merge([part("a", "abc1234"), part("b", "abc1234", log="b")])
    assert [r["name"] for r in m["logs"]] == ["a", "b"] and m["commits"] == {"abc1234": 2}
    assert [x["logs"] for x in m["settings"]["merged_from"]] == [["a"], ["b"]]
    with pytest.raises(ValueError, match="one clean commit"):
        ref.merge([part("a", "abc1234"), part("c", "def5678", log="c")])
    with pytest.raises(ValueError, match="one clean commit"):
        ref.merge([part("d", "abc1234", dirty=True)])
    with pytest.raises(ValueError, match="in two parts"):
        ref.merge([part("a", "abc1234"), part("e", "abc1234")])


def test_the_verdict_reader_reads_both_layouts():
    old = {"measurement": {"t_start": 0.0, "t_end": 4.8},
           "verdict": {"missing": ["joint_coulomb", "plant.a"], "unexplained": False,
                       "reason": "found joint_coulomb; more", "added": ["joint_coulomb"]}}
    v = verdicts.read_verdict(old)
    assert v["outcome"] == "found" and v["headline"] == "found joint_coulomb"
    assert v["effects"] == ["a_correction", "dry_friction"]
    new = {"verdict": {"outcome": "unexplained", "headline": "something is missing",
                       "missing": [], "findings": [], "unexplained": True,
                       "closest": ["joint_quadratic_drag"]}}
    v = verdicts.read_verdict(new)
    assert v["outcome"] == "unexplained" and v["effects"] == []
    assert verdicts.read_verdict({"verdict": {"findings": [{"name": "angle_scale"}]}})[
        "effects"] == ["other:angle_scale"]
    # a finding the data cannot tell from others; a start the workbench trimmed
    v = verdicts.read_verdict({"verdict": {
        "outcome": "found", "headline": "found joint_viscous.b", "missing": ["joint_viscous.b"],
        "findings": [{"name": "joint_viscous.b",
                      "cannot_be_told_apart_from": ["joint_coulomb", "joint_stribeck"]}],
        "trimmed": {"t0": 0.2}}})
    assert v["effects"] == ["viscous_off"] and v["alternatives"] == ["dry_friction"]
    assert v["start"] == {"trimmed": {"t0": 0.2}}
    with pytest.raises(ValueError, match="no 'verdict' object"):
        verdicts.read_verdict({"ranking": []})
    refv = {"dry_friction": True, "quadratic_drag": False, "a_correction": True}
    assert verdicts.agree(refv, set(), ["a_correction", "dry_friction"]) == (True, [])
    ok, diffs = verdicts.agree(refv, set(), ["quadratic_drag"])
    assert not ok and len(diffs) == 3
    # an effect the reference calls contested counts either way
    assert verdicts.agree(refv, {"quadratic_drag"},
                          ["a_correction", "dry_friction", "quadratic_drag"])[0]


def test_real_verdicts_refuses_a_bad_reference(tmp_path, capsys):
    bad = tmp_path / "r.json"
    bad.write_text(json.dumps({"study": "ident_confusion"}))
    with pytest.raises(SystemExit):
        verdicts.main(["--reference", str(bad), "--out", str(tmp_path / "o.json")])
    assert "expected real_reference" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        verdicts.main(["--reference", str(tmp_path / "none.json"),
                       "--out", str(tmp_path / "o.json")])
    assert "expected the JSON of analyses/real_reference.py" in capsys.readouterr().err


@pytest.mark.slow
def test_the_study_of_the_control_swing_renders(tmp_path):
    out = tmp_path / "real_reference.json"
    assert ref.main(["--logs", "--out", str(out)]) == 0
    study = json.loads(out.read_text())
    (r,) = study["logs"]
    assert r["name"] == "synthetic" and r["verdict"]["effects"]["dry_friction"]
    assert not r["verdict"]["effects"]["quadratic_drag"]
    np.testing.assert_allclose(r["start"]["free_start"], 0.15, atol=0.02)
    md = gen_trust.render("real_reference", tmp_path)
    assert "#### `synthetic`" in md and "Reference verdict: dry friction: **yes**" in md
