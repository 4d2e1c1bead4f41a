"""The noise level and resolution of channels as other tools write them (issue 26):
rounded CSVs, integer counts times a scale, offset grids, channels at rest."""

import numpy as np
import pytest

from workbench.ident.data.noise import noise_level, printed_decimals, quantisation_step, resolution


def _swing(n=20000, dt=1e-3, amp=0.4, w=6.0):
    t = np.arange(n) * dt
    return np.pi + amp * np.exp(-0.05 * t) * np.sin(w * t) + 0.05 * np.sin(1.3 * w * t)


def _printed(y, decimals):
    return np.array([float(f"%.{decimals}f" % v) for v in y])


@pytest.mark.parametrize("decimals", [4, 5, 6, 7, 8])
@pytest.mark.parametrize("counts", [4096, 8192, 10000])
def test_a_rounded_encoder_channel_keeps_its_grid(decimals, counts):
    q = 2 * np.pi / counts
    if q < 4 * 10.0 ** -decimals:
        pytest.skip("the print is as coarse as the encoder: tested apart")
    y = _printed(q * np.round(_swing() / q) + 0.123, decimals)
    r = resolution(y)
    assert r.decimals == decimals
    np.testing.assert_allclose(r.step, q, rtol=10.0 ** -decimals / q)
    assert r.on_grid >= 0.99
    np.testing.assert_allclose(noise_level(y), q / np.sqrt(12), rtol=0.1)


def test_the_issue_case_a_12_bit_encoder_printed_with_six_decimals():
    q = 2 * np.pi / 4096
    y = _printed(q * np.round(_swing() / q), 6)
    steps = np.unique(np.round(np.diff(np.unique(y)), 6))
    assert {0.001533, 0.001534} <= set(steps.tolist())     # the print's two step sizes
    np.testing.assert_allclose(quantisation_step(y), q, rtol=1e-4)


def test_integer_counts_times_a_scale_and_an_offset():
    q = 2 * np.pi / 5000
    k = np.round(_swing() / q).astype(np.int64)
    for y in (k * q, k * q - 1.7, (k - 12345) * q):
        np.testing.assert_allclose(quantisation_step(y), q, rtol=1e-9)


def test_a_resting_rounded_channel_has_a_noise_level_above_zero():
    # an angle that rests on one level for most of the run: most third differences are
    # exactly 0; the level must not read 0 (it crashed diagnose, issue 26)
    q = 2 * np.pi / 4096
    y = np.full(5000, 0.01)
    y[2000:2200] += 2.6 * q * np.sin(np.linspace(0, np.pi, 200))
    y = _printed(q * np.round(y / q), 6)
    nl = noise_level(y)
    assert nl > 0
    np.testing.assert_allclose(nl, q / np.sqrt(12), rtol=1e-3)


def test_a_constant_channel_has_its_printed_resolution_as_floor():
    assert noise_level(np.full(100, 0.5)) > 0
    y = np.full(100, 0.5)
    y[50] = 0.5003                       # printed with four decimals
    assert resolution(y).decimals == 4
    assert noise_level(y) >= 1e-4 / np.sqrt(12)


def test_analog_noise_is_not_taken_for_a_grid():
    rng = np.random.default_rng(3)
    y = _swing() + rng.normal(0, 1e-4, 20000)
    assert quantisation_step(y) == 0.0
    np.testing.assert_allclose(noise_level(y), 1e-4, rtol=0.1)


def test_the_print_is_the_grid_when_it_is_coarser_than_the_encoder():
    q = 2 * np.pi / 16384
    y = _printed(q * np.round(_swing() / q), 3)
    r = resolution(y)
    np.testing.assert_allclose(r.step, 1e-3)
    assert noise_level(y) >= 1e-3 / np.sqrt(12)


def test_a_few_interpolated_samples_do_not_hide_the_grid():
    q = 2 * np.pi / 4096
    y = q * np.round(_swing() / q)
    y[100:5000:500] += 0.37 * q          # ten samples off the grid (interpolated gaps)
    np.testing.assert_allclose(quantisation_step(y), q, rtol=1e-9)


def test_printed_decimals():
    assert printed_decimals(np.array([0.1, 0.25, 3.0])) == 2
    assert printed_decimals(np.array([1.0, 2.0])) == 0
    assert printed_decimals(np.array([np.pi])) is None


def test_resampled_encoder_keeps_its_grid_as_the_floor():
    """Interpolated onto a uniform grid (``--resample``), an encoder channel is off any
    grid where it moves; its samples at rest are not, and their grid is the floor (the
    noise level read 1e-11..1e-14 before)."""
    rng = np.random.default_rng(4)
    t = np.arange(0, 20, 1e-3)
    q = 2 * np.pi / 4096
    a = np.where(t < 10, 0.5 * np.sin(2 * np.pi * 0.7 * t), 0.0)
    tj = np.sort(t + rng.uniform(-3e-4, 3e-4, t.size))
    y = np.interp(t, tj, q * np.round(np.interp(tj, t, a) / q))
    assert resolution(y).step == 0.0
    np.testing.assert_allclose(noise_level(y), q / np.sqrt(12) * np.sqrt(2 / 3), rtol=1e-6)


@pytest.mark.parametrize("rate", [100.0, 200.0, 1000.0, 5000.0])
@pytest.mark.parametrize("timing", ["jitter", "dropped"])
def test_noise_at_irregular_instants_and_through_the_interpolation(rate, timing):
    """Samples at jittered instants, or with samples dropped: differences would mix the
    slope times the timing error into the noise; the polynomial through the neighbours
    at their true instants does not. Interpolated onto a uniform grid, the noise's std
    scales by interpolation_gain."""
    from workbench.ident.data.noise import interpolation_gain, noise_level_irregular

    rng = np.random.default_rng(int(rate) + (7 if timing == "dropped" else 0))
    dt = 1.0 / rate
    t = np.arange(int(30 * rate)) * dt
    if timing == "jitter":
        t = np.sort(t + rng.uniform(-0.3, 0.3, t.size) * dt)
    else:
        t = t[rng.uniform(size=t.size) > 0.1]
    sig = 5e-5
    e = rng.normal(0.0, sig, t.size)
    y = 0.5 * np.exp(-0.05 * t) * np.sin(2 * np.pi * 0.8 * t) + e
    np.testing.assert_allclose(noise_level_irregular(t, y), sig, rtol=0.1)
    tn = np.arange(t[0], t[-1], dt)
    g = interpolation_gain(t, tn)
    assert 0.7 < g < 1.0
    np.testing.assert_allclose(noise_level_irregular(t, y) * g,
                               np.sqrt(np.mean(np.interp(tn, t, e) ** 2)), rtol=0.1)


def test_interpolation_gain_is_one_on_the_same_grid_and_half_way_sqrt_half():
    from workbench.ident.data.noise import interpolation_gain

    t = np.arange(100) * 1e-3
    assert interpolation_gain(t, t) == 1.0
    np.testing.assert_allclose(interpolation_gain(t, t[:-1] + 0.5e-3), np.sqrt(0.5))


def test_a_resampled_log_keeps_the_noise_of_its_written_samples(tmp_path):
    """load_measurement(resample=...) estimates the noise on the samples as written and
    scales it through the interpolation; a window and the size guard's decimation (every
    q-th sample, each with its noise) keep it."""
    from workbench.ident.data.measurements import load_measurement
    from workbench.ident.data.size import fit_to_budget

    rng = np.random.default_rng(11)
    dt = 1e-3
    t = np.sort(np.arange(20000) * dt + rng.uniform(-0.3, 0.3, 20000) * dt)
    e = {"alpha": rng.normal(0, 5e-5, t.size), "x": rng.normal(0, 1e-5, t.size)}
    alpha = np.pi + 0.4 * np.sin(6 * t) + e["alpha"]
    x = 0.05 * np.sin(2 * t) + e["x"]
    u = 0.1 * np.cos(2 * t)
    f = tmp_path / "jitter.csv"
    np.savetxt(f, np.column_stack([t, u, x, alpha]), delimiter=",", header="t,u,x,alpha",
               comments="", fmt="%.12g")
    m = load_measurement(f, resample=dt)
    assert set(m.noise) == {"alpha", "x"}
    for ch in ("alpha", "x"):
        truth = np.sqrt(np.mean(np.interp(m.time, t, e[ch]) ** 2))
        np.testing.assert_allclose(m.noise_std(ch), truth, rtol=0.1)
    assert m.window(1.0, 5.0).noise == m.noise
    dec, decision = fit_to_budget(m, max_samples=5000)
    assert decision.action != "none" and dec.noise == m.noise
    for ch in ("alpha", "x"):   # the kept samples' error: the same level
        kept = np.interp(dec.time, t, e[ch])
        np.testing.assert_allclose(dec.noise_std(ch), np.sqrt(np.mean(kept ** 2)), rtol=0.1)
