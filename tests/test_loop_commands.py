"""``workbench simulate`` and ``workbench compare``, and the files every loop command
writes reloading as exactly what the command computed (issue 27)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from workbench.commands import main
from workbench.errors import OptionError
from workbench.ident.evidence.check import check_model
from workbench.ident.data.export import write_series
from workbench.ident.data.measurements import load_measurement
from workbench.studies.truth import rig_run
from workbench.model.params import Parameters

SENSORS = ["--counts", "10000", "--noise-alpha", "5e-5", "--noise-x", "1e-5",
           "--quant-x", "1e-5"]


def _simulate(tmp_path, *extra, name="run.csv", params=None):
    out = tmp_path / name
    argv = ["simulate", "--kind", "hanging", "--duration", "4", "--rate", "500", "--seed",
            "3", *SENSORS, "--out", str(out), *extra]
    if params:
        argv += ["--params", str(params)]
    assert main(argv) == 0
    return out


def _no_friction_model(tmp_path, effects="[effects.joint_viscous]\nb = 0.002\n"):
    f = tmp_path / "model.toml"
    f.write_text(effects)
    return f


# -- simulate ----------------------------------------------------------------------------
def test_simulate_writes_the_truth_run_exactly(tmp_path, capsys):
    out = _simulate(tmp_path, "--json", str(tmp_path / "run.json"))
    text = capsys.readouterr().out
    assert "seed 3" in text and "joint_coulomb (m_R0 = 0.01" in text
    assert "10000 counts/rev" in text and f"wrote {out}" in text
    rig = Parameters.default().replace(quant_alpha=2 * math.pi / 10000, noise_std_alpha=5e-5,
                                       noise_std_x=1e-5, quant_x=1e-5)
    meas, info = rig_run(rig, "hanging", seed=3, rate_hz=500.0, duration_s=4.0)
    back = load_measurement(out)
    # every value reads back as the same double
    np.testing.assert_array_equal(back.time, meas.time)
    np.testing.assert_array_equal(back.outputs, meas.outputs)
    np.testing.assert_array_equal(back.inputs, meas.inputs)
    rec = json.loads((tmp_path / "run.json").read_text())
    assert rec["seed"] == 3 and rec["counts"] == 10000 and rec["input"] == "multisine"
    assert rec["samples"] == meas.n == 2000
    # the record's rig reloads as the simulated rig (its values, effects and sensors)
    assert Parameters.from_mapping(rec["rig"]).digest() == \
        rig.replace(sample_time=1.0 / 500).digest()
    # the sensors are the ones asked for: the encoder grid and the noise level
    steps = np.diff(np.unique(np.round(back.alpha / (2 * math.pi / 10000))))
    assert set(steps.tolist()) <= {1.0, 2.0, 3.0}


def test_simulate_effects_and_sensors_come_from_the_file(tmp_path):
    rig = Parameters.default().without_effect("joint_coulomb")
    rig.set_effect("input_delay", {"d": 0.02})
    rig = rig.replace(noise_std_alpha=1e-4, quant_alpha=0.0)
    pf = rig.save(tmp_path / "rig.toml")
    out = tmp_path / "run.csv"
    assert main(["simulate", "--params", str(pf), "--kind", "hanging", "--duration", "3",
                 "--rate", "200", "--seed", "5", "--out", str(out)]) == 0
    meas, info = rig_run(Parameters.load(pf), "hanging", seed=5, rate_hz=200.0,
                         duration_s=3.0)
    assert info["effects"] == {"joint_viscous": {"b": 0.002}, "input_delay": {"d": 0.02}}
    assert info["counts"] is None and info["noise_alpha"] == 1e-4
    np.testing.assert_array_equal(load_measurement(out).outputs, meas.outputs)


def test_simulate_freeswing_and_balancing(tmp_path, capsys):
    fs = tmp_path / "swing.mat"
    assert main(["simulate", "--kind", "freeswing", "--duration", "3", "--rate", "500",
                 "--alpha0", "2.0", "--out", str(fs)]) == 0
    m = load_measurement(fs, columns="t=t,u=u,x=x,alpha=alpha")
    assert np.all(m.u == 0) and np.all(m.x == 0)
    assert abs(m.alpha[0] - (math.pi - 2.0)) < 1e-3 and not m.excited()["x"]
    bal = tmp_path / "bal.csv"
    assert main(["simulate", "--kind", "balancing", "--compensation", "observer",
                 "--duration", "4", "--rate", "500", "--seed", "2", "--out", str(bal)]) == 0
    assert "compensation observer" in capsys.readouterr().out
    b = load_measurement(bal)
    assert b.excited()["x"] and float(np.max(np.abs(b.alpha))) < 0.3   # it stays upright


@pytest.mark.parametrize("argv, match", [
    (["--rate", "10"], r"rate_hz = 10\.0 Hz.*above 20 Hz"),
    (["--counts", "0"], r"--counts = 0: expected an integer in \[4, "),
    (["--noise-alpha", "-1"], r"--noise-alpha = -1\.0: expected a number in \[0, 1\] rad"),
    (["--seed", "-1"], r"--seed = -1: expected an integer in \[0, "),
    (["--alpha0", "nan"], r"--alpha0 = nan: expected a number in \[-pi, pi\] rad"),
    (["--duration", "0.001"], r"gives 1 sample"),
])
def test_simulate_bad_options_name_the_value(tmp_path, capsys, argv, match):
    import re

    rc = main(["simulate", "--kind", "hanging", "--out", str(tmp_path / "r.csv"), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and re.search(match, err), err
    assert not (tmp_path / "r.csv").exists()


def test_simulate_never_replaces_a_file(tmp_path, capsys):
    out = _simulate(tmp_path)
    before = out.read_bytes()
    for extra in ([], ["--force"]):     # a measurement file: not even with --force
        assert main(["simulate", "--kind", "hanging", "--duration", "2", "--out", str(out),
                     *extra]) == 2
        assert "measurement file" in capsys.readouterr().err
    assert out.read_bytes() == before
    j = tmp_path / "r.json"
    j.write_text("{}")
    assert main(["simulate", "--kind", "hanging", "--duration", "2", "--out",
                 str(tmp_path / "new.csv"), "--json", str(j)]) == 2
    assert "--force" in capsys.readouterr().err and not (tmp_path / "new.csv").exists()
    assert main(["simulate", "--kind", "hanging", "--duration", "2", "--out",
                 str(tmp_path / "r.txt")]) == 2
    assert ".csv or .mat" in capsys.readouterr().err


def test_write_series_checks_its_columns(tmp_path):
    with pytest.raises(OptionError, match="different lengths"):
        write_series(tmp_path / "a.csv", {"t": np.zeros(3), "u": np.zeros(4)})
    with pytest.raises(OptionError, match="column name '1x'"):
        write_series(tmp_path / "a.csv", {"1x": np.zeros(3)})
    with pytest.raises(OptionError, match=r"\.csv or \.mat"):
        write_series(tmp_path / "a.txt", {"t": np.zeros(3)})


# -- compare -----------------------------------------------------------------------------
def test_compare_prints_the_fit_the_tests_and_where_it_fails(tmp_path, capsys):
    run = _simulate(tmp_path)
    model = _no_friction_model(tmp_path)
    capsys.readouterr()
    assert main(["compare", str(run), "--params", str(model), "--out", str(tmp_path / "c"),
                 "--json", str(tmp_path / "c.json")]) == 0
    text = capsys.readouterr().out
    chk = check_model(load_measurement(run), Parameters.load(model))
    fit = chk.comparison.fit_percent
    assert f"alpha   {fit['alpha']:.2f}" in text and fit["alpha"] < 90
    assert "Residual tests:" in text and "Where the model fails:" in text
    assert "outside the noise band" in text and "jump" in text
    assert "Ranking" not in text                      # no ranking
    for f in ("compare.png", "residuals.png", "series.csv"):
        assert (tmp_path / "c" / f).stat().st_size > 0
    # the series read back as the comparison, bit for bit
    back = np.genfromtxt(tmp_path / "c" / "series.csv", delimiter=",", names=True)
    assert list(back.dtype.names) == list(chk.series())
    for name, v in chk.series().items():
        np.testing.assert_array_equal(back[name], v)
    np.testing.assert_array_equal(back["alpha_residual"], back["alpha"] - back["alpha_model"])
    j = json.loads((tmp_path / "c.json").read_text())
    assert j["comparison"]["fit_percent"] == pytest.approx(fit)
    assert j["model"]["effects"] == ["joint_viscous"] and j["failures"]


def test_compare_never_replaces_its_series(tmp_path, capsys):
    run = _simulate(tmp_path)
    model = _no_friction_model(tmp_path)
    out = tmp_path / "c"
    assert main(["compare", str(run), "--params", str(model), "--out", str(out)]) == 0
    before = (out / "series.csv").read_bytes()
    capsys.readouterr()
    assert main(["compare", str(run), "--params", str(model), "--out", str(out),
                 "--force"]) == 2
    assert "measurement file" in capsys.readouterr().err
    assert (out / "series.csv").read_bytes() == before


def test_compare_figure_keeps_the_initial_transient_off_the_scale():
    import matplotlib

    matplotlib.use("Agg")
    from workbench.ident.plots import plot_compare

    t = np.arange(3000) * 1e-3
    y = np.column_stack([np.sin(t), 0.1 * np.cos(t)])
    model = y.copy()
    model[:, 1] += 1e-4 * np.sin(50 * t)
    model[:100, 1] += 0.03 * np.exp(-t[:100] / 0.02)    # the initial-state spike
    fig = plot_compare(t, y, {"model": (model, {"alpha": 99.0, "x": 95.0})},
                       transient_s=0.25)
    axr = fig.axes[3]                                   # the x residual panel
    lo, hi = axr.get_ylim()
    assert -3e-4 < lo < -1e-4 and 1e-4 < hi < 3e-4      # the rest fills the panel
    notes = [tx.get_text() for tx in axr.texts]
    assert any("-0.03" in s and "off the axis" in s for s in notes), notes
    fig.canvas.draw()
    for ax in fig.axes[::2]:                            # legends above the data
        leg = ax.get_legend().get_window_extent()
        assert leg.y0 >= ax.get_window_extent().y1 - 1
    import matplotlib.pyplot as plt

    plt.close(fig)


# -- the written files reload as what was computed ---------------------------------------
def test_every_written_model_file_is_the_model(tmp_path, capsys):
    # params --write: the set, also one without any effect (an empty [effects] table)
    none = _no_friction_model(tmp_path, "[effects]\n")
    assert Parameters.load(none).effects == {}
    for src in (None, none):
        out = tmp_path / f"p-{src is None}.toml"
        assert main(["params", "--write", str(out)] + (["--params", str(src)] if src else [])) == 0
        want = Parameters.default() if src is None else Parameters.load(none)
        assert Parameters.load(out).digest() == want.digest()
        assert "[effects]" in out.read_text()
    # diagnose --out: a model without effects that stays without them, and one that gains
    # dry friction; each file is the diagnosed model (its digest in the JSON report) with
    # the run's sensors in [sim]
    run = _simulate(tmp_path)
    for label, extra in (("none", ["--no-parameters", "--candidates", "angle_offset"]),
                         ("add", ["--add", "joint_coulomb", "--candidates", "joint_coulomb"])):
        d, j = tmp_path / f"d-{label}", tmp_path / f"d-{label}.json"
        assert main(["diagnose", str(run), "--params", str(none), "--no-progress", "--out",
                     str(d), "--json", str(j), *extra]) == 0
        text = capsys.readouterr().out
        loaded = Parameters.load(d / "model.toml")
        rep = json.loads(j.read_text())["final"]
        assert loaded.digest() == rep["digest"]
        assert list(loaded.effects) == rep["effects"]
        assert loaded.sim == pytest.approx(rep["sim"])
        assert loaded.sim["quant_alpha"] == pytest.approx(2 * math.pi / 10000, rel=1e-6)
        assert loaded.sim["quant_x"] == pytest.approx(1e-5, rel=1e-6)
        assert loaded.sim["noise_std_x"] == pytest.approx(1e-5, rel=0.2)
        # the final model printed: each value with its interval, and the initial state
        assert "Final model: effects" in text and "initial state (95 % intervals): alpha =" in text
        if label == "none":
            assert loaded.effects == {} and "Final model: effects none" in text
        else:
            assert list(loaded.effects) == ["joint_coulomb"]
            m_R0 = rep["parameters"]["joint_coulomb.m_R0"]
            lo, hi = m_R0["ci95"]
            # printed to the place of the interval width's second digit
            row = next(ln for ln in text.splitlines() if ln.startswith("joint_coulomb.m_R0 "))
            shown = [float(w.strip("[],")) for w in row.split()[1:4]]
            np.testing.assert_allclose(shown, [m_R0["value"], lo, hi], rtol=0,
                                       atol=(hi - lo) / 20)


# -- the speed of compare: what it imports, and the same numbers without scipy.signal ---
def test_compare_imports_neither_scipy_signal_nor_scipy_stats():
    import subprocess
    import sys

    code = ("import sys, workbench.commands, workbench.commands.ident, workbench.ident.evidence.check, "
            "workbench.ident.data.export, workbench.ident.plots; "
            "print(sorted(m for m in ('scipy.signal', 'scipy.stats', 'scipy.io') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]", f"workbench compare imports {out} (a second of its start)"


def test_filters_are_scipy_signal_bit_for_bit():
    from scipy import signal, stats

    from workbench.ident.data.filters import correlate_full, savgol
    from workbench.ident.data.noise import NORMAL_MAD

    rng = np.random.default_rng(7)
    for _ in range(40):
        n = int(rng.integers(9, 3000))
        y = np.cumsum(rng.normal(size=n)) * rng.uniform(1e-4, 10.0)
        w = min(int(rng.integers(3, 40)) * 2 + 1, n - (1 - n % 2))
        po, d = int(rng.integers(0, min(4, w - 1) + 1)), int(rng.integers(0, 4))
        dt = float(rng.uniform(1e-4, 0.1))
        np.testing.assert_array_equal(
            savgol(y, w, po, deriv=d, delta=dt),
            signal.savgol_filter(y, w, po, deriv=d, delta=dt, mode="interp"))
        u = rng.normal(size=int(rng.integers(1, 3000)))
        c, lags = correlate_full(y, u)
        np.testing.assert_array_equal(c, signal.correlate(y, u, mode="full", method="fft"))
        np.testing.assert_array_equal(lags, signal.correlation_lags(y.size, u.size, "full"))
        assert np.median(np.abs(y - np.median(y))) / NORMAL_MAD == \
            stats.median_abs_deviation(y, scale="normal")
    with pytest.raises(OptionError, match="odd window"):
        savgol(np.zeros(10), 4, 2)
    with pytest.raises(OptionError, match="one-dimensional real"):
        correlate_full(np.zeros((2, 2)), np.zeros(3))


@pytest.mark.parametrize("v, lo, hi, expect", [
    # two significant digits of the width 3.2e-5 set the place: 1e-6
    (0.0100099, 0.00999379, 0.010026, ("0.010010", "0.009994", "0.010026")),
    # at most six significant digits, however narrow the interval
    (2.856451, 2.856432, 2.856469, ("2.85645", "2.85643", "2.85647")),
    # at least two of the value, however wide
    (0.5, -30.7, 31.7, ("0.50", "-30.70", "31.70")),
    # below six decimals: scientific, the same digits
    (2.5e-7, 1.04e-7, 4.01e-7, ("2.5e-07", "1.0e-07", "4.0e-07")),
    # no usable interval: six significant digits each
    (0.0123, 0.012, math.inf, ("0.0123", "0.012", "inf")),
])
def test_final_model_values_round_to_their_interval(v, lo, hi, expect):
    from workbench.ident.fitting.modelfile import _nums

    assert _nums(v, lo, hi) == expect


def test_compare_writes_the_same_files_with_and_without_its_figure_child(tmp_path,
                                                                          monkeypatch):
    run = _simulate(tmp_path)
    model = _no_friction_model(tmp_path)
    for fork in ("1", "0"):
        monkeypatch.setenv("WORKBENCH_FORK", fork)
        assert main(["compare", str(run), "--params", str(model), "--out",
                     str(tmp_path / f"c{fork}")]) == 0
    for f in ("compare.png", "residuals.png", "series.csv"):
        assert (tmp_path / "c1" / f).read_bytes() == (tmp_path / "c0" / f).read_bytes()
    assert not [p for p in tmp_path.rglob(".*") if p.name.startswith(".workbench-staging")]


def test_compare_leaves_nothing_when_it_fails_while_its_figure_child_draws(tmp_path,
                                                                          monkeypatch, capsys):
    import workbench.ident.data.export as export

    run = _simulate(tmp_path)
    model = _no_friction_model(tmp_path)

    def broken(path, series):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(export, "write_series", broken)
    # the child is ended while the staging folder still exists (else a child still
    # drawing could write into, and so make again, a folder already cleaned up)
    import workbench.commands.forked as forked

    seen: dict = {"staging": None, "at_close": []}
    submit, close = forked.ForkedCall.submit, forked.ForkedCall.close

    def submit_spy(self, fn, *args):
        seen["staging"] = Path(args[-1])
        return submit(self, fn, *args)

    def close_spy(self):
        if seen["staging"] is not None:
            seen["at_close"].append(seen["staging"].exists())
        return close(self)

    monkeypatch.setattr(forked.ForkedCall, "submit", submit_spy)
    monkeypatch.setattr(forked.ForkedCall, "close", close_spy)
    out = tmp_path / "c"
    assert main(["compare", str(run), "--params", str(model), "--out", str(out)]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert not out.exists() or list(out.iterdir()) == []
    assert seen["at_close"] and seen["at_close"][0] is True
    assert not seen["staging"].exists()
