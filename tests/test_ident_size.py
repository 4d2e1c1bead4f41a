"""The size guard of the diagnose loop (issue 9, speed and size): a run above the sample
budget is decimated or cut, with a message saying exactly what was done."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.commands import main
from workbench.errors import OptionError
from workbench.ident.data.measurements import from_arrays
from workbench.ident.data.size import (BASE_BYTES, BYTES_PER_SAMPLE, HOLD_ERROR_FRACTION,
                                  MIN_SAMPLES, fit_to_budget, hold_error, memory_budget,
                                  sample_budget)


def _run(duration=10.0, dt=1e-3):
    """A driven run: slow multisine input and angle well below the new Nyquist rates."""
    t = np.arange(int(round(duration / dt))) * dt
    u = 0.2 * np.sin(2 * np.pi * 0.7 * t) + 0.05 * np.sin(2 * np.pi * 3.1 * t)
    x = np.cumsum(u) * dt
    alpha = np.pi - 0.2 * np.cos(2 * np.pi * 1.3 * t) + 0.01 * np.sin(2 * np.pi * 7 * t)
    # on the sensors' grids (1e-5 m, 4096 counts): the noise levels the guard compares with
    x, alpha = np.round(x / 1e-5) * 1e-5, np.round(alpha / (2 * np.pi / 4096)) * (2 * np.pi / 4096)
    return from_arrays(t, u, x, alpha, source="long run")


def test_long_run_is_decimated_with_a_message():
    meas = _run()                                  # 10 000 samples at 1 kHz
    new, d = fit_to_budget(meas, max_samples=2500)
    assert (d.action, d.factor, d.samples_before, d.samples_after) == ("decimated", 4, 10000,
                                                                        2500)
    # the rate as stated, the same span (within one new sample interval)
    assert new.n == d.samples_after
    np.testing.assert_allclose(1 / new.dt, d.rate_after_hz, rtol=1e-9)
    np.testing.assert_allclose(d.rate_after_hz, 250.0)
    assert new.time[0] == meas.time[0]
    assert meas.time[-1] - new.time[-1] < new.dt
    assert d.message in new.notes and meas.notes == new.notes[:-1]
    for s in ("10000 samples at 1000 Hz", "2500 samples at 250 Hz", "decimated by 4",
              "every 4th sample", "mean over each new sample interval", "budget of 2500"):
        assert s in d.message
    # the outputs are sampled (the noise stays white, on the encoder grid); the held
    # input is averaged over each new interval, so it moves the plant as before
    np.testing.assert_array_equal(new.alpha, meas.alpha[::4])
    np.testing.assert_allclose(new.u, meas.u.reshape(-1, 4).mean(axis=1), rtol=1e-12)
    assert new.measured == meas.measured and new.source == meas.source


def test_below_the_lowest_rate_the_run_is_cut():
    meas = _run()
    # 10 000 samples into 1000: decimating by 10 would leave 100 Hz; 5 (200 Hz) then cut
    new, d = fit_to_budget(meas, max_samples=1000)
    assert (d.action, d.factor, new.n) == ("decimated and cut", 5, 1000)
    np.testing.assert_allclose(1 / new.dt, 200.0)
    assert "cut to the first 1000 of 2000 samples" in d.message
    assert "less than 200 Hz" in d.message
    np.testing.assert_allclose(d.t_end - d.t_start, 999 / 200.0)
    # a 200 Hz log is only cut (first samples kept as they are)
    slow = _run(duration=20.0, dt=5e-3)
    new, d = fit_to_budget(slow, max_samples=1500)
    assert (d.action, d.factor, new.n) == ("cut", 1, 1500)
    np.testing.assert_array_equal(new.outputs, slow.outputs[:1500])
    assert "decimated" not in d.message and "cut to the first 1500 of 4000" in d.message


def test_a_run_within_the_budget_is_left_alone():
    meas = _run(duration=2.0)
    new, d = fit_to_budget(meas, max_samples=2000)
    assert new is meas and d.action == "none" and d.message == ""


def test_sample_budget_follows_the_memory_budget(monkeypatch):
    assert sample_budget(2.0) == (2 * 2 ** 30 - BASE_BYTES) // BYTES_PER_SAMPLE
    assert sample_budget(0.01) == MIN_SAMPLES
    monkeypatch.setenv("WORKBENCH_MEMORY_GB", "1.5")
    assert memory_budget() == int(1.5 * 2 ** 30)
    _, d = fit_to_budget(_run(duration=2.0), memory_gb=0.01)   # budget: MIN_SAMPLES
    assert d.action == "decimated" and d.samples_after == 1000
    assert "GiB of memory" in d.message


@pytest.mark.parametrize("kw, match", [
    ({"max_samples": 10}, r"max_samples = 10; expected an integer >= 1000"),
    ({"max_samples": 2500.0}, r"max_samples = 2500.0; expected an integer"),
    ({"max_samples": True}, r"max_samples = True; expected an integer"),
    ({"max_samples": 2000, "memory_gb": 1.0}, r"give at most one of them"),
    ({"memory_gb": -1.0}, r"memory_gb = -1.0; expected a number of GiB in \[0.001, 4096\]"),
    ({"memory_gb": 1e300}, r"memory_gb = 1e\+300; expected a number of GiB in \[0.001, 4096\]"),
    ({"memory_gb": "2"}, r"memory_gb = '2'; expected a number of GiB"),
    ({"min_rate_hz": 0.0}, r"min_rate_hz = 0.0; expected a positive rate"),
    ({"carriage": (0.05,)}, r"carriage = \(0.05,\); expected \(T1 \[s\], a \[m\]\)"),
    ({"carriage": (0.05, -0.5)}, r"carriage = \(0.05, -0.5\); expected .* two positive"),
    ({"carriage": (float("nan"), 0.5)}, r"carriage = \(nan, 0.5\); expected"),
])
def test_bad_options_are_refused(kw, match):
    with pytest.raises(OptionError, match=match):
        fit_to_budget(_run(duration=2.0), **kw)


def test_bad_memory_variable_is_refused(monkeypatch):
    monkeypatch.setenv("WORKBENCH_MEMORY_GB", "lots")
    with pytest.raises(OptionError, match=r"WORKBENCH_MEMORY_GB = 'lots'; expected a number"):
        sample_budget()
    monkeypatch.setenv("WORKBENCH_MEMORY_GB", "0")
    with pytest.raises(OptionError, match=r"WORKBENCH_MEMORY_GB = '0'; expected a number of GiB in"):
        sample_budget()
    for v in ("", "1e300", "inf"):
        monkeypatch.setenv("WORKBENCH_MEMORY_GB", v)
        with pytest.raises(OptionError, match=r"expected a number of GiB in \[0.001, 4096\]"):
            sample_budget()


def test_cli_prints_and_json_records_the_guard(tmp_path, capsys):
    meas = _run(duration=4.0)
    f = tmp_path / "run.csv"
    np.savetxt(f, np.column_stack([meas.time, meas.u, meas.x, meas.alpha]), delimiter=",",
               header="t,u,x,alpha", comments="", fmt="%.10g")
    out = tmp_path / "d.json"
    assert main(["diagnose", str(f), "--max-samples", "2000", "--no-progress", "--candidates",
                 "joint_coulomb", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "2000 samples, dt 0.002 s" in text
    assert "note: size guard: the run has 4000 samples" in text
    rep = json.loads(out.read_text())
    assert rep["settings"]["size"]["action"] == "decimated"
    assert rep["settings"]["size"]["samples_after"] == rep["measurement"]["samples"] == 2000
    assert any(n.startswith("size guard:") for n in rep["measurement"]["notes"])
    assert main(["diagnose", str(f), "--max-samples", "5", "--no-progress"]) == 2
    assert "--max-samples = 5: expected an integer in [1000, " in capsys.readouterr().err


def test_a_10khz_null_run_decimated_names_nothing():
    # the size guard's decimation must not invent a fault: a held input averaged, the
    # outputs sampled (an anti-alias filter sampled and held lagged the input by half a
    # new sample interval, and an actuator effect was named)
    from workbench.ident.search.diagnose import diagnose
    from workbench.studies.truth import truth_run

    meas, model, _, _ = truth_run("hanging", 424242, rates=(10000.0,), min_s=30, max_s=30,
                                  max_samples=300000)
    d = diagnose(meas, model, auto=True, max_steps=1, max_samples=4000)
    # the budget asks for 50 (200 Hz); the held-input check stops at the largest factor
    # whose block means stay within a quarter of the noise
    size = d.settings["size"]
    assert 10 < size["factor"] <= 50 and size["hold_error"] <= HOLD_ERROR_FRACTION
    assert size["hold_limited"] == (size["factor"] < 50)
    assert d.verdict["missing"] == [] and not d.verdict["unexplained"]


def _prbs_run(rate=5000.0, duration=20.0, hold=0.15, seed=3):
    """A PRBS command switching every ``hold`` s and the carriage of (3) it moves, with
    a position encoder of 1e-5 m."""
    from workbench.ident.fitting.simulate import prbs

    dt = 1 / rate
    t, u = prbs(duration, dt, amplitude=0.3, hold=hold, seed=seed)
    e = np.exp(-dt / 0.05)
    v = np.zeros_like(u)
    for k in range(1, u.size):
        v[k] = e * v[k - 1] + (1 - e) * u[k - 1]
    x = np.round(np.cumsum(v) * dt / 1e-5) * 1e-5
    alpha = np.round((np.pi - 0.1 * np.cos(2 * np.pi * t)) / 2e-3) * 2e-3
    return from_arrays(t, u, x, alpha, source="prbs run")


def test_hold_error_is_the_carriage_loops_response_to_the_held_means():
    # against the identification model's own simulation of the carriage: the samples'
    # input at 5 kHz versus the block means held over the decimated step
    from workbench.ident.fitting.model import pendulum_model
    from workbench.ident.fitting.simulate import Simulator
    from workbench.model.params import Parameters

    meas = _prbs_run(duration=3.0)
    prm = Parameters.default()
    mdl, q = pendulum_model(()), 20
    x0 = [np.pi, 0.0, 0.0, 0.0]
    fine = Simulator(mdl, meas.dt).run(x0, meas.u, prm.vector(), np.zeros(0)).states[::q, 2]
    ub = meas.u[:meas.u.size // q * q].reshape(-1, q).mean(axis=1)
    coarse = Simulator(mdl, q * meas.dt, n_sub=q).run(x0, ub, prm.vector(), np.zeros(0)).states[:, 2]
    err = hold_error(meas.u, meas.dt, q, prm.plant["T1"])
    np.testing.assert_allclose(err[:coarse.size], fine[:coarse.size] - coarse, atol=1e-9)
    assert np.abs(err).max() > 1e-5          # a switch mid-interval: above the encoder step
    # every divisor of the switching grid (750 samples) holds the command exactly
    assert np.abs(hold_error(meas.u, meas.dt, 15, prm.plant["T1"])).max() < 1e-12


def test_decimation_stops_where_the_held_means_would_misfit():
    # 5 kHz into 5000 samples asks for a factor 20; a PRBS switching every 750 samples
    # is held exactly by 15, so the run is decimated by 15 and cut, with the reason
    meas = _prbs_run()
    plain, d0 = fit_to_budget(meas, max_samples=5000)
    assert d0.factor == 20 and not d0.hold_limited and np.isnan(d0.hold_error)
    new, d = fit_to_budget(meas, max_samples=5000, carriage=(0.05, 0.5))
    assert (d.action, d.factor, new.n, d.hold_limited) == ("decimated and cut", 15, 5000, True)
    assert d.hold_error <= HOLD_ERROR_FRACTION
    for s in ("decimated only by 15, not by 20", "T1 = 0.05 s",
              "decimating further would add that model error"):
        assert s in d.message
    # a smooth command changes within a block too: by 4 the held means misfit x by a
    # third of its quantisation noise, by 3 (and every smaller factor) within the limit
    _, d = fit_to_budget(_run(), max_samples=2500, carriage=(0.05, 0.5))
    assert (d.factor, d.hold_limited) == (3, True) and d.hold_error <= HOLD_ERROR_FRACTION
    # without a carriage model (fit_to_budget alone) the budget's factor as before
    assert fit_to_budget(_run(), max_samples=2500)[1].factor == 4


def test_the_calibrations_5khz_prbs_run_is_held_exactly_by_15_not_20():
    # the range run of the calibration (seed 70008: hanging, PRBS, 5 kHz, 19.6 s) whose
    # decimation by 20 named T1, a dead time and an acceleration limit on the true model
    from workbench.ident.data.size import _hold_ratio
    from workbench.studies.truth import truth_run

    meas, model, _, s = truth_run("hanging", 70008, rates=[1000.0, 2000.0, 5000.0, 10000.0],
                                  min_s=10, max_s=300, max_samples=600_000)
    assert (s["input"], s["rate_hz"], meas.n) == ("prbs", 5000.0, 98132)
    T1, a = model.plant["T1"], model.plant["a"]
    assert _hold_ratio(meas, 20, T1, a) > 0.7 and _hold_ratio(meas, 15, T1, a) < 1e-9
    _, d = fit_to_budget(meas, max_samples=5000, carriage=(T1, a))
    assert (d.factor, d.samples_after, d.hold_limited) == (15, 5000, True)


def test_diagnose_refuses_what_is_not_a_measurement_or_a_model():
    from workbench.errors import InputTypeError
    from workbench.ident.search.diagnose import diagnose
    from workbench.model.params import Parameters

    with pytest.raises(InputTypeError, match="params = str; expected a Parameters"):
        diagnose(_run(duration=2.0), "model.toml")
    with pytest.raises(InputTypeError, match="meas = ndarray; expected a Measurement"):
        diagnose(np.zeros((10, 3)), Parameters.default())
