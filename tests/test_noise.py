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


def _carriage(rate, dur=30.0, T1=0.03, seed=1, switch_s=0.05, kp=None, sig=5e-6):
    """The carriage's velocity loop (``v' = (u - v) / T1``, ``x' = v``, the command held
    between samples, solved exactly) under a PRBS command switching every ``switch_s``
    or, with ``kp``, under feedback ``u = -kp (y - r)`` on its noisy position ``y``:
    the command, the measured position and the noise."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    n = int(dur * rate)
    p = np.exp(-dt / T1)
    hold = max(1, int(round(switch_s * rate)))
    prbs = np.repeat(rng.choice([-0.2, 0.2], n // hold + 1), hold)[:n]
    ref = 0.05 * np.sign(np.sin(2 * np.pi * 0.4 * np.arange(n) * dt))
    e = rng.normal(0.0, sig, n)
    x, y, u = np.zeros(n), np.zeros(n), np.zeros(n)
    v = 0.0
    for k in range(n):
        y[k] = x[k] + e[k]
        u[k] = prbs[k] if kp is None else -kp * (y[k] - ref[k])
        if k < n - 1:
            x[k + 1] = x[k] + u[k] * dt + (v - u[k]) * T1 * (1 - p)
            v = u[k] + (v - u[k]) * p
    return u, y, e


@pytest.mark.parametrize("rate", [100.0, 200.0])
def test_the_motion_a_switching_command_drives_is_not_read_as_noise(rate):
    """At 100-200 Hz a carriage under a PRBS moves at every sample, and its differences
    read 1.1-2 times its noise; with the command the motion it drives is fitted out of
    them (the corpus's x at 200 Hz read 1.13-1.5 times the truth)."""
    u, y, e = _carriage(rate)
    sig = float(np.sqrt(np.mean(e ** 2)))
    assert noise_level(y) > 1.1 * sig                     # without the command
    np.testing.assert_allclose(noise_level(y, u), sig, rtol=0.05)
    q = 1e-5                                              # on an encoder's grid too
    yq = q * np.round(y / q)
    err = float(np.sqrt(np.mean((yq - (y - e)) ** 2)))
    np.testing.assert_allclose(noise_level(yq, u), err, rtol=0.05)


@pytest.mark.parametrize("rate", [200.0, 1000.0, 5000.0])
@pytest.mark.parametrize("kp", [5.0, 60.0])
def test_a_command_that_feeds_back_the_noise_does_not_take_it_out(rate, kp):
    """Under feedback the command holds the measured noise; fitting the differences on
    it must not remove the noise (the inputs are known, the regressors few)."""
    u, y, e = _carriage(rate, kp=kp, seed=2)
    np.testing.assert_allclose(noise_level(y, u), np.sqrt(np.mean(e ** 2)), rtol=0.03)


def test_the_measurement_passes_its_inputs_to_the_noise_level():
    from workbench.ident.data.measurements import from_arrays

    u, y, e = _carriage(200.0)
    t = np.arange(u.size) / 200.0
    m = from_arrays(t, u, y, np.pi + 0.01 * np.sin(t))
    np.testing.assert_allclose(m.noise_std("x"), np.sqrt(np.mean(e ** 2)), rtol=0.05)


def _jittered_csv(path, t, cols, fmt="%.12g"):
    np.savetxt(path, np.column_stack([t, *cols]), delimiter=",", header="t,u,x,alpha",
               comments="", fmt=fmt)


def test_a_part_of_a_resampled_log_has_the_noise_of_its_own_written_samples(tmp_path):
    """A window, or the part the size guard keeps, of a resampled log: the noise of the
    written samples it was interpolated from, not the whole log's (a free swing that
    ends at rest on its encoder's grid read 1.26-1.46 times its swinging part's)."""
    from workbench.ident.data.measurements import load_measurement
    from workbench.ident.data.size import fit_to_budget

    rng = np.random.default_rng(12)
    dt = 1e-3
    n = 40000
    t = np.sort(np.arange(n) * dt + rng.uniform(-0.3, 0.3, n) * dt)
    sig = np.where(t < 10.0, 2e-4, 5e-5)                   # quieter after 10 s
    e = rng.normal(0.0, 1.0, n) * sig
    alpha = np.pi + 0.4 * np.sin(6 * t) + e
    x = 0.05 * np.sin(2 * t) + rng.normal(0.0, 1e-5, n)
    _jittered_csv(tmp_path / "j.csv", t, [0.1 * np.cos(2 * t), x, alpha])
    m = load_measurement(tmp_path / "j.csv", resample=dt)
    w = m.window(1.0, 9.0)
    part = np.sqrt(np.mean(np.interp(w.time, t, e) ** 2))
    assert m.noise_std("alpha") < 0.5 * part              # the whole log's is no answer
    np.testing.assert_allclose(w.noise_std("alpha"), part, rtol=0.1)
    cut, decision = fit_to_budget(m, max_samples=2000)    # every 5th sample, then cut
    assert decision.action == "decimated and cut"
    kept = np.sqrt(np.mean(np.interp(cut.time, t, e) ** 2))
    np.testing.assert_allclose(cut.noise_std("alpha"), kept, rtol=0.1)


def test_a_decimated_resampled_log_compares_samples_as_far_apart_as_its_own(tmp_path):
    """At 5 kHz a print's rounding of a carriage moving up to 0.75 of a print step per
    sample is correlated from sample to sample, and the differences of the written
    samples read it 1.1 times too high; the size guard keeps every 25th grid sample,
    whose errors are not, and the estimate compares written samples as far apart (the
    corpus's c00-060: 1.33 times the truth before, 1.1 after)."""
    from workbench.ident.data.measurements import load_measurement
    from workbench.ident.data.noise import interpolation_gain, noise_level_irregular
    from workbench.ident.data.size import fit_to_budget

    rng = np.random.default_rng(13)
    dt = 2e-4
    n = 100000
    tk = np.arange(n) * dt
    t = tk + rng.uniform(-1, 1, n) * 3e-3 * dt          # jitter beyond the loader's 1e-3
    x_true = 0.2 * np.sin(2 * np.pi * 0.3 * tk)
    x = np.round(x_true + rng.normal(0, 2e-6, n), 4)     # printed with four decimals
    alpha = np.pi + 0.3 * np.sin(2 * np.pi * 0.8 * tk) + rng.normal(0, 1e-4, n)
    _jittered_csv(tmp_path / "p.csv", t, [0.1 * np.cos(2 * np.pi * 0.3 * tk), x, alpha],
                  fmt="%.10f")
    m = load_measurement(tmp_path / "p.csv", resample=dt)
    dec, decision = fit_to_budget(m, max_samples=3000, min_rate_hz=200.0)
    assert (decision.factor, decision.samples_after) == (25, 3000)
    err = np.interp(m.time, t, x - x_true)
    kept = np.sqrt(np.mean(err[:3000 * 25:25] ** 2))
    np.testing.assert_allclose(dec.noise_std("x"), kept, rtol=0.05)
    # every written sample of the kept span compared with its neighbours: too high
    span = t <= dec.time[-1] + dt
    every = noise_level_irregular(t[span], x[span]) * interpolation_gain(t[span], dec.time)
    assert every > 1.08 * kept


@pytest.mark.parametrize("dither", [0.25, 0.4])
def test_an_encoder_dithered_by_a_noise_below_its_step_reads_its_rms_error(dither):
    """A noise below the encoder's step flips the reading between two or three levels:
    far from a Gaussian, so the mean absolute deviation of its differences read 0.78 of
    the RMS error (c00-089 of the corpus); the clipped RMS of the differences is the
    error's RMS for white errors of any distribution."""
    rng = np.random.default_rng(int(100 * dither))
    q = 2 * np.pi / 4096
    n = 20000
    t = np.arange(n) / 2000.0
    a = 0.01 + 6 * q * np.sin(2 * np.pi * 0.3 * t)         # moving over a few steps
    y = q * np.round((a + rng.normal(0.0, dither * q, n)) / q)
    err = float(np.sqrt(np.mean((y - a) ** 2)))
    np.testing.assert_allclose(noise_level(y), err, rtol=0.07)


def test_a_jittered_encoder_channel_reads_the_rms_of_its_slope_times_jitter(tmp_path):
    """A carriage on a 10 um grid, its stamps off by up to 0.18 intervals at 100 Hz: read
    at their stamps its values are off by the slope times the jitter, a distribution
    with heavy tails (the slope varies); its mean absolute deviation read 0.85 of the
    RMS (c00-000), the clipped RMS reads it."""
    from workbench.ident.data.noise import noise_level_resampled

    rng = np.random.default_rng(14)
    rate = 100.0
    dt = 1.0 / rate
    n = 4000
    tk = np.arange(n) * dt
    f = lambda s: 0.05 * np.sin(2 * np.pi * 0.2 * s) * np.sin(2 * np.pi * 0.03 * s)  # noqa: E731
    y = 1e-5 * np.round((f(tk) + rng.normal(0, 5e-6, n)) / 1e-5)
    t = np.sort(tk + rng.uniform(-1, 1, n) * 0.18 * dt)
    grid = np.arange(t[0], t[-1], dt)
    err = np.sqrt(np.mean(np.interp(grid, t, y - f(t)) ** 2))
    np.testing.assert_allclose(noise_level_resampled(t, y, grid), err, rtol=0.07)


@pytest.mark.parametrize("rate", [200.0, 500.0])
def test_the_motion_a_switching_command_drives_is_not_read_as_noise_at_irregular_instants(rate):
    """The same carriage with 3 % of its samples dropped: the polynomial residuals of the
    written samples read the PRBS's motion as noise, unless the command's residuals are
    fitted out of them (the corpus's x, decimated to 200 Hz from logs with dropped
    samples, read 1.19 and 1.24 times the truth). At 100 Hz this carriage still reads
    1.11 times its noise with the command."""
    from workbench.ident.data.noise import noise_level_irregular

    u, y, e = _carriage(rate)
    keep = np.random.default_rng(5).random(u.size) > 0.03
    t = np.arange(u.size)[keep] / rate
    u, y, e = u[keep], y[keep], e[keep]
    sig = float(np.sqrt(np.mean(e ** 2)))
    if rate <= 200.0:                                     # without the command
        assert noise_level_irregular(t, y) > 1.1 * sig
    np.testing.assert_allclose(noise_level_irregular(t, y, u), sig, rtol=0.05)
