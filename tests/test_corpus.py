"""The corpus of logs as other tools write them (analyses/foreign_corpus.py): its
writers give logs the workbench reads back sample for sample, its plan is seeded and
covers every variant, and diagnose's printed verdict agrees with its JSON on the
corpus's cases."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import stats

from workbench.ident.data.measurements import load_measurement
from tests.conftest import verdict_consistent

ROOT = Path(__file__).resolve().parents[1]


def _corpus():
    spec = importlib.util.spec_from_file_location("foreign_corpus",
                                                  ROOT / "analyses" / "foreign_corpus.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


fc = _corpus()


def _sig(n: int, rate: float, q: float, seed: int, free: bool = False,
         counts: bool = False) -> dict:
    """A hanging swing on an encoder grid of step q, as :func:`signals` returns it."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    t = np.arange(n) * dt
    alpha = np.pi - 0.2 * np.cos(2 * np.pi * 0.8 * t) + rng.normal(0, 1e-4, n)
    x = 0.05 * np.sin(2 * np.pi * 0.3 * t)
    zero = float(np.pi + rng.uniform(-1, 1)) if counts else None
    noisy = {"u": 0.1 * np.cos(2 * np.pi * 0.3 * t), "x": 1e-5 * np.round(x / 1e-5),
             "alpha": np.round((alpha - zero) / q) if counts else q * np.round(alpha / q)}
    if free:
        noisy["u"] = np.zeros(n)
        noisy["x"] = np.zeros(n)
    return {"t": t, "t_true": t, "noisy": noisy, "clean": noisy, "clean_full": noisy,
            "dt": dt, "step": {"alpha": q, "x": 1e-5}, "zero": zero,
            "measured": {"t": True, "u": not free, "x": not free, "alpha": True}}


def _case(writer: str, **kw) -> dict:
    return {"id": "w", "writer": writer, "decimals": None, "header": "workbench",
            "layout": None, "oned": None, "time_mode": "regular", "rate_hz": 500.0, **kw}


@settings(max_examples=25, deadline=None)
@given(d=st.integers(4, 8), counts=st.integers(1024, 10000),
       rate=st.sampled_from(fc.RATES), header=st.sampled_from(["workbench", "foreign"]),
       free=st.booleans(), seed=st.integers(0, 2 ** 16))
def test_csv_writer_round_trips(tmp_path_factory, d, counts, rate, header, free, seed):
    sig = _sig(400, rate, 2 * np.pi / counts, seed, free=free)
    case = _case("csv", decimals=d, header=header, rate_hz=rate)
    log = fc.write_log(sig, case, tmp_path_factory.mktemp("csv"))
    m = load_measurement(log["path"], columns=log["columns"])
    assert m.n == 400 and m.measured["x"] == (not free)
    np.testing.assert_allclose(m.dt, 1.0 / rate, rtol=1e-9)
    # the numbers the file holds, and those within half the printed resolution
    np.testing.assert_array_equal(m.alpha, log["written"]["alpha"])
    assert np.max(np.abs(m.alpha - sig["noisy"]["alpha"])) <= 0.5 * 10.0 ** -d + 1e-12
    if not free:
        np.testing.assert_array_equal(m.x, log["written"]["x"])


@settings(max_examples=25, deadline=None)
@given(d=st.sampled_from([None, 6, 7, 8]), counts=st.integers(1024, 10000),
       seed=st.integers(0, 2 ** 16))
def test_counts_writer_round_trips_on_an_offset_grid(tmp_path_factory, d, counts, seed):
    q = 2 * np.pi / counts
    sig = _sig(400, 1000.0, q, seed, counts=True)
    log = fc.write_log(sig, _case("counts", decimals=d), tmp_path_factory.mktemp("counts"))
    m = load_measurement(log["path"], columns=log["columns"])
    assert m.n == 400
    want = sig["zero"] + sig["noisy"]["alpha"] * q
    tol = 1e-12 if d is None else 0.5 * 10.0 ** -d + 1e-12
    assert np.max(np.abs(m.alpha - want)) <= tol
    # the grid is offset: count 0 lies at no multiple of the step
    assert abs(sig["zero"] / q - round(sig["zero"] / q)) > 1e-6 or sig["zero"] == 0


@pytest.mark.parametrize("layout", fc.MAT_LAYOUTS)
@pytest.mark.parametrize("oned", ["row", "column"])
@pytest.mark.parametrize("free", [False, True])
def test_mat_writer_round_trips_in_every_layout(tmp_path, layout, oned, free):
    sig = _sig(300, 200.0, 2 * np.pi / 4096, 3, free=free)
    log = fc.write_log(sig, _case("mat", layout=layout, oned=oned, header=None), tmp_path)
    assert log["path"].suffix == ".mat" and log["columns"]
    m = load_measurement(log["path"], columns=log["columns"])
    assert m.n == 300 and m.measured["x"] == (not free)
    np.testing.assert_array_equal(m.time, sig["t"])
    np.testing.assert_array_equal(m.alpha, sig["noisy"]["alpha"])
    if not free:
        np.testing.assert_array_equal(m.u, sig["noisy"]["u"])


def test_irregular_logs_are_refused_with_the_resample_hint_and_read_with_it(tmp_path):
    sig = _sig(500, 500.0, 2 * np.pi / 4096, 5)
    keep = np.ones(500, bool)
    keep[100:104] = False
    sig = {**sig, "t": sig["t"][keep], "noisy": {k: v[keep] for k, v in sig["noisy"].items()}}
    log = fc.write_log(sig, _case("csv", decimals=6), tmp_path)
    with pytest.raises(ValueError, match="--resample DT"):
        load_measurement(log["path"])
    m = load_measurement(log["path"], resample=1 / 500.0)
    assert m.n == 500


def test_the_noise_truth_of_a_jittered_log_holds_the_slope_times_the_stamps_error(tmp_path):
    """Values sampled at k dt and stamped k dt + jitter are off, read at their stamps, by
    the slope times the jitter: the truth holds that error (every model's residual does);
    at the true instants (``truth_true_instants``) the error is the sensor's alone."""
    rate, n, jit = 200.0, 4000, 0.15
    dt = 1.0 / rate
    rng = np.random.default_rng(8)
    tk = np.arange(n) * dt
    f = {"u": lambda t: 0.1 * np.cos(2 * np.pi * 0.3 * t),
         "x": lambda t: 0.05 * np.sin(2 * np.pi * 1.1 * t),
         "alpha": lambda t: np.pi - 0.2 * np.cos(2 * np.pi * 0.8 * t)}
    clean = {ch: f[ch](tk) for ch in f}
    e = {"x": rng.normal(0, 2e-6, n), "alpha": rng.normal(0, 1e-4, n)}
    noisy = {"u": clean["u"], "x": clean["x"] + e["x"], "alpha": clean["alpha"] + e["alpha"]}
    t = tk + rng.uniform(-1, 1, n) * jit * dt
    sig = {"t": t, "t_true": tk, "noisy": noisy, "clean": clean, "clean_full": clean,
           "dt": dt, "step": {"alpha": 0.0, "x": 0.0}, "zero": None,
           "measured": {"t": True, "u": True, "x": True, "alpha": True}}
    np.testing.assert_allclose(fc.clean_at(sig, "x", tk), clean["x"], atol=1e-15)
    log = fc.write_log(sig, _case("mat", layout="vars", oned="column", time_mode="jitter",
                                  rate_hz=rate, id="j"), tmp_path)
    read = fc._noise_read(log["path"], log["columns"], dt, sig, log["written"])
    m = load_measurement(log["path"], columns=log["columns"], resample=dt)
    for ch in ("x", "alpha"):
        at_stamp = noisy[ch] - f[ch](t)        # the error read at the stamp
        np.testing.assert_allclose(read[ch]["truth"], np.sqrt(np.mean(
            np.interp(m.time, t, at_stamp) ** 2)), rtol=1e-3)
        np.testing.assert_allclose(read[ch]["truth_true_instants"], np.sqrt(np.mean(
            np.interp(m.time, t, e[ch]) ** 2)), rtol=1e-9)
    # x: the slope times the jitter is many times the sensor's noise
    assert read["x"]["truth"] > 5 * read["x"]["truth_true_instants"]


def test_plan_is_seeded_and_covers_every_variant():
    a, b = fc.plan(120, 0), fc.plan(120, 0)
    assert a == b and fc.plan(120, 1) != a
    assert len({c["id"] for c in a}) == 120 and len({c["seed"] for c in a}) == 120
    held = sum(c["held_out"] for c in a)
    # a seeded 30 % share: within the binomial's 99.9 % range
    lo, hi = stats.binom.ppf([0.0005, 0.9995], 120, 0.3)
    assert lo <= held <= hi
    for key, values in (("writer", fc.WRITERS), ("time_mode", fc.TIME_MODES),
                        ("group", fc.GROUPS), ("layout", fc.MAT_LAYOUTS)):
        assert set(values) <= {c[key] for c in a}, key
    assert {4, 5, 6, 7, 8} <= {c["decimals"] for c in a if c["writer"] == "csv"}
    assert {c["kind"] for c in a if c["group"] == "balancing"} == {"upright_none",
                                                                   "upright_observer"}
    for c in a:
        assert c["rate_hz"] * c["duration_s"] <= fc.MAX_FILE_SAMPLES + 1e-6
        assert fc.DURATION_S[0] <= c["duration_s"] <= fc.DURATION_S[1]
        assert c["fault"] is None or c["fault"] in fc.FAULTS[c["group"]]
        assert c["release_s"] == 0 or (c["group"] != "balancing"
                                       and 0.1 <= c["release_s"] <= 0.3)
    assert any(c["release_s"] for c in a)
    assert sum(c["fault"] is None for c in a) == 60
    with pytest.raises(ValueError, match="held_out"):
        fc.plan(3, 0, held_out=1.0)


def test_verdict_problems_finds_a_print_that_disagrees():
    v = {"outcome": "nothing_missing", "headline": "nothing significant is missing",
         "details": "d", "missing": [], "significant": False, "unexplained": False,
         "findings": [], "closest": []}
    out = "x\nVerdict: nothing significant is missing\n  d\nFinal fit: alpha 99 %\n"
    assert fc.verdict_problems(out, v) == []
    assert fc.verdict_problems(out.replace("nothing significant is missing",
                                           "found joint_coulomb"), v)
    assert fc.verdict_problems(out, {**v, "unexplained": True})
    assert fc.verdict_problems("no verdict here", v) == ["no 'Verdict:' line printed"]


def test_summary_counts_false_discoveries_with_the_clopper_pearson_bound():
    def rec(i, fault, missing, held=False):
        return {"id": f"r{i}", "group": "hanging", "held_out": held, "fault": fault,
                "status": "ok", "missing": missing, "unexplained": False, "agree": True,
                "false_discovery": bool(missing) if fault is None else
                any(m != fault for m in missing),
                "detected": None if fault is None else fault in missing,
                "noise_ratio": {"alpha": 1.05}, "writer": "csv", "decimals": 6,
                "layout": None, "oned": None, "header": "workbench",
                "time_mode": "regular", "rate_hz": 500.0, "duration_s": 10.0,
                "release_s": 0.0, "cpu_s": 1.0}
    rs = [rec(i, None, []) for i in range(19)] + [rec(19, None, ["joint_coulomb"])]
    rs += [rec(20, "joint_coulomb", ["joint_coulomb"]), rec(21, "input_delay", []),
           rec(22, None, [], held=True)]
    s = fc.summarise(rs)
    row = s["parts"]["tuning"][0]
    assert row["kind"] == "hanging" and (row["fd"], row["null"]) == (1, 20)
    np.testing.assert_allclose(row["fd_bound"], stats.beta.ppf(0.95, 2, 19))
    assert (row["detected"], row["faulty"], row["noise_within"]) == (1, 2, 22)
    assert s["parts"]["held_out"][0]["null"] == 1
    assert s["failures"]["false_discovery"] == ["r19"]
    assert s["failures"]["not_detected"] == ["r21"]
    assert "hanging" in fc.table(s)


@pytest.fixture(scope="module")
def tiny_cases(tmp_path_factory):
    """Three tiny cases of the quick plan (a CSV, an encoder-counts log, a .mat), each
    diagnosed by the command with a short candidate list."""
    plan = fc.plan(12, 3, quick=True)
    picked = []
    for w in ("csv", "counts", "mat"):
        picked.append(next(c for c in plan if c["writer"] == w and c not in picked))
    root = tmp_path_factory.mktemp("corpus")
    return [(fc.run_case(c, str(root / c["id"]), max_samples=1000, max_steps=1,
                         candidates=["joint_coulomb", "angle_offset"], oracle=False),
             root / c["id"]) for c in picked]


def test_tiny_corpus_cases_print_the_verdict_their_json_holds(tiny_cases):
    for rec, folder in tiny_cases:
        assert rec["status"] == "ok" and rec["exit"] == 0, rec.get("error")
        assert not rec["internal_error"] and rec["traceback"] is None
        j = json.loads((folder / f"{rec['id']}-diagnose.json").read_text())
        verdict_consistent(j["verdict"])
        assert rec["printed_headline"] == j["verdict"]["headline"]
        assert rec["agree"], rec["disagreements"]
        # the noise truth is measured per channel and the ratio recorded
        assert set(rec["noise_ratio"]) == set(rec["truth"]["noise_rms_read"])
        assert all(r > 0 for r in rec["noise_ratio"].values())


@pytest.mark.slow
def test_full_corpus_has_no_internal_error_and_one_verdict(tmp_path):
    # the committed study's plan (reports/studies/foreign_corpus.json): about 40 min of
    # diagnose on one core
    out = tmp_path / "corpus"
    assert fc.main(["--cases", "90", "--max-samples", "2000", "--no-oracle", "--workers",
                    "2", "--out", str(out)]) == 0
    study = json.loads(out.with_suffix(".json").read_text())
    fail = study["summary"]["failures"]
    assert fail["internal_error"] == [] and fail["print_json_disagree"] == []


def test_corpus_study_is_compacted_and_rendered_on_the_trust_page(tiny_cases, tmp_path):
    def load(name, path):
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod

    commit_study = load("commit_study", ROOT / "analyses" / "commit_study.py")
    gen_trust = load("gen_trust", ROOT / "docs" / "gen_trust.py")
    recs = [{**r, "commit": "abc1234"} for r, _ in tiny_cases]
    study = {"study": "foreign_corpus", "planned_cases": 12, "wall_s": 60.0, "cpu_s": 30.0,
             "settings": {"seed": 3, "command": "python analyses/foreign_corpus.py --quick",
                          "commit": "abc1234"},
             "cases": recs, "summary": fc.summarise(recs)}
    src = tmp_path / "corpus.json"
    src.write_text(json.dumps(study))
    home = tmp_path / "studies"
    assert commit_study.main([str(src), "--home", str(home)]) == 0
    compact = json.loads((home / "corpus.json").read_text())
    assert compact["commits"] == {"abc1234": 3} and len(compact["runs"]) == 3
    assert compact["runs"][0][0] == recs[0]["id"]
    # compacting a compact study keeps it
    assert commit_study.compact(compact, "x")["runs"] == compact["runs"]
    md = gen_trust.render("foreign_corpus", home)
    assert "reports/studies/corpus.json" in md and "Held-out part" in md
    row = study["summary"]["parts"]["tuning"][-1]
    assert f"| all | {row['cases']} | {row['internal_errors']} |" in md
    assert "print vs JSON disagree" in md
