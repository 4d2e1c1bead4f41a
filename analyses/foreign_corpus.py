"""A corpus of logs as other tools write them, and ``workbench diagnose`` run on each.

Every case is one of the workbench's seeded truth runs (:func:`workbench.studies.truth.truth_pair`:
a hanging pendulum under a rich input, a free swing, or balancing under the workbench's
controller and observer, without or with observer-based compensation), with no hidden
fault (null) or one (a library effect at its clear magnitude, or the rod length ``a``
15 % off), written to a file the way another tool would write it:

- **writer** ``csv``: every column printed with ``%.{d}f``, ``d`` = 4..8 (a spreadsheet
  or a logger's export), under the workbench's header or foreign names with a column
  map; ``counts``: the angle as integer encoder counts times the scale plus the angle of
  count 0 (an encoder zeroed anywhere), printed in full or with 6..8 decimals; ``mat``:
  a MATLAB v5 file (:func:`scipy.io.savemat`) in one of the layouts
  :mod:`workbench.ident.data.measurements` reads through a column map (plain variables, one
  struct, Simulink ``Signal.time`` / ``Signal.signals.values`` structs), as row or
  column vectors;
- **time** ``regular``; ``dropped``: 0.2..5 % of the samples missing in gaps of 1..10;
  ``jitter``: every time stamp off by up to 1e-4..0.2 sample intervals (below
  ``UNIFORM_TOL`` the log reads as uniform; above it ``diagnose`` refuses it and the
  runner gives it ``--resample DT``, as the message tells a user);
- **rate** 100 Hz..10 kHz and **duration** 5 s..5 min (log-uniform, at most
  ``MAX_FILE_SAMPLES`` samples in the file; ``diagnose --max-samples`` brings the
  log within the study's budget by its size guard);
- **release**: the first 0.1..0.3 s of a hanging run or a free swing held and moved by
  hand (a smooth excursion of 0.02..0.1 rad that ends at rest at the run's start),
  not free.

A seeded share (``--held-out``, 30 %) of the cases is held out: never used for tuning,
reported apart. Per case the record holds the truth (the fault and its values, the error
RMS per channel of the values as written against the noise-free run at the instants
their stamps give (:func:`_noise_read`), the sensors' nominal noise, the encoder step and the printed resolution), the workbench's noise level
per channel (from the diagnose JSON's residual analysis, and on the log as read, with
:func:`workbench.ident.data.noise.resolution`) and its ratio to the truth, the exit code, any
internal error and traceback, the JSON verdict (``outcome``, ``headline``, the effects
found), whether the printed ``Verdict:`` line agrees with it (:func:`verdict_problems`),
false discovery and detection (with the oracle of
:func:`workbench.studies.truth.effect_trace` on the noise-free run: is the fault visible
at the sensors' resolution at all). The summaries (false discoveries per kind with the
one-sided 95 % Clopper-Pearson bound, detection, the noise accuracy, internal errors)
come for the tuning part and the held-out part separately, and per variant.

The rates and rules are those of ``analyses/ident_calibration.py`` (``DETECT``, ``WRONG``,
``cp_bound``, ``found``, ``named_else``), which this script loads, not copies.

Run: ``nice -n 10 python analyses/foreign_corpus.py [--cases 90] [--seed 0]
[--max-samples 2000] [--workers 1] [--no-oracle] [--budget-min M]
[--out reports/foreign-corpus]``; writes
``OUT.json`` and ``OUT.md`` (the tables); the case files go to ``--keep DIR`` (default:
a temporary folder, removed). ``--only ID ...`` runs chosen cases of the plan,
``--from-json FILE`` makes the tables again from a study's cases. ``python
analyses/commit_study.py reports/foreign-corpus.json`` puts it in ``reports/studies/``,
from which ``docs/gen_trust.py`` makes the trust page's corpus tables.
"""

from __future__ import annotations

import argparse
import importlib.util
import io
import json
import os
import re
import resource
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import scipy.io as sio

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _calibration():
    """``analyses/ident_calibration.py`` as a module (its rules and bounds are reused)."""
    spec = importlib.util.spec_from_file_location("ident_calibration",
                                                  HERE / "ident_calibration.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


CAL = _calibration()

#: the kinds of the corpus and the truth-run kinds each draws from
GROUPS = {"hanging": ("hanging",), "freeswing": ("freeswing",),
          "balancing": ("upright_none", "upright_observer")}
#: the faults hidden per group (``plant.a``: the truth's rod length 15 % longer than the
#: model's), each one the calibration detects on that kind (``DETECT``, ``WRONG``)
FAULTS = {"hanging": ("joint_coulomb", "joint_quadratic_drag", "input_delay",
                      "actuator_lag", "plant.a"),
          "freeswing": ("joint_coulomb", "joint_quadratic_drag", "plant.a"),
          "balancing": ("input_delay", "actuator_lag", "plant.a")}
#: the rod length's factor in a ``plant.a`` case (the calibration's ``WRONG``)
WRONG_A = dict(CAL.WRONG["hanging"])["a"]
#: sample rates drawn from [Hz]
RATES = (100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0, 10000.0)
#: durations drawn from, log-uniform [s]
DURATION_S = (5.0, 300.0)
#: at most this many samples in a file (the duration is cut to it: 5 min up to 1 kHz)
MAX_FILE_SAMPLES = 300_000
#: writers and their shares; time-axis variants and theirs
WRITERS = {"csv": 0.45, "counts": 0.3, "mat": 0.25}
TIME_MODES = {"regular": 0.5, "dropped": 0.2, "jitter": 0.3}
MAT_LAYOUTS = ("vars", "struct", "simulink")
#: share of the hanging and free-swing cases with a release transient, and its length [s]
RELEASE_SHARE, RELEASE_S = 0.3, (0.1, 0.3)
#: a channel's noise level counts as right within this relative error of the truth
NOISE_TOL = 0.10
#: the diagnose call of every case (besides the file, the model and the JSON)
DIAGNOSE_ARGS = ("--auto", "--no-progress", "--jobs", "1")
#: the exit code of a refused input and the words of the refusal that --resample cures
EXIT_USAGE = 2
RESAMPLE_HINT = "--resample DT"
#: the console script ``workbench`` (the package has no ``__main__``)
CONSOLE = "import sys; from workbench.commands import main; sys.exit(main())"
#: foreign column names (a CSV whose header is not the workbench's)
FOREIGN = {"t": "time_s", "u": "v_cmd", "x": "cart_pos", "alpha": "theta"}


# ----------------------------------------------------------------------------- the plan

def plan(n_cases: int, seed: int, held_out: float = 0.3, quick: bool = False) -> list[dict]:
    """The corpus's cases, drawn from ``seed``.

    Parameters
    ----------
    n_cases : int
        Number of cases; the groups take turns (hanging, free swing, balancing), each
        group alternating null cases and its faults in turn.
    seed : int
        Seeds every draw; case ``i`` simulates truth run ``seed * 100000 + 90000 + i``.
    held_out : float
        Share of the cases drawn as held out, in [0, 1).
    quick : bool
        Tiny cases for the tests: 4 s at 200 Hz, no release, no long logs.

    Returns
    -------
    list of dict
        One case per entry: ``id``, ``seed``, ``group``, ``kind``, ``fault`` (None for a
        null case), ``held_out`` and the format (``writer``, ``decimals``, ``header``,
        ``layout``, ``oned``, ``time_mode``, ``drop_fraction``, ``jitter``, ``rate_hz``,
        ``duration_s``, ``release_s``).
    """
    if not isinstance(n_cases, int) or n_cases < 1:
        raise ValueError(f"n_cases = {n_cases!r}; expected a positive integer")
    if not 0.0 <= held_out < 1.0:
        raise ValueError(f"held_out = {held_out!r}; expected a share in [0, 1)")
    rng = np.random.default_rng([seed, 26])
    groups = list(GROUPS)
    turn = {g: 0 for g in groups}
    cases = []
    for i in range(n_cases):
        g = groups[i % len(groups)]
        k = turn[g]
        turn[g] += 1
        # null, fault 1, null, fault 2, ...: half the cases null
        fault = None if k % 2 == 0 else FAULTS[g][(k // 2) % len(FAULTS[g])]
        kind = GROUPS[g][(k // 2) % len(GROUPS[g])] if len(GROUPS[g]) > 1 else GROUPS[g][0]
        writer = str(rng.choice(list(WRITERS), p=list(WRITERS.values())))
        mode = str(rng.choice(list(TIME_MODES), p=list(TIME_MODES.values())))
        rate = float(rng.choice(RATES))
        dur = float(np.exp(rng.uniform(*np.log(DURATION_S))))
        dur = min(dur, MAX_FILE_SAMPLES / rate)
        case = {"id": f"c{seed:02d}-{i:03d}", "seed": seed * 100_000 + 90_000 + i,
                "group": g, "kind": kind, "fault": fault,
                "held_out": bool(rng.random() < held_out),
                "writer": writer,
                "decimals": (int(rng.integers(4, 9)) if writer == "csv" else
                             (None if rng.random() < 0.5 else int(rng.integers(6, 9)))
                             if writer == "counts" else None),
                "header": str(rng.choice(["workbench", "foreign"])) if writer != "mat" else None,
                "layout": str(rng.choice(MAT_LAYOUTS)) if writer == "mat" else None,
                "oned": str(rng.choice(["row", "column"])) if writer == "mat" else None,
                "time_mode": mode,
                "drop_fraction": float(np.exp(rng.uniform(np.log(0.002), np.log(0.05))))
                if mode == "dropped" else 0.0,
                "jitter": float(np.exp(rng.uniform(np.log(1e-4), np.log(0.2))))
                if mode == "jitter" else 0.0,
                "rate_hz": rate, "duration_s": dur,
                "release_s": float(rng.uniform(*RELEASE_S))
                if g != "balancing" and rng.random() < RELEASE_SHARE else 0.0}
        if quick:
            case.update(rate_hz=200.0, duration_s=4.0, release_s=0.0)
        cases.append(case)
    return cases


# ------------------------------------------------------------------ making a case's log

def simulate(case: dict):
    """The case's truth run and its noise-free twin (one simulation).

    Returns
    -------
    meas, clean : Measurement
    model, truth : Parameters
    sensors : dict
        As :func:`workbench.studies.truth.truth_pair` returns them.
    """
    from workbench.studies.truth import truth_pair

    fault = case["fault"]
    wrong = ("a", WRONG_A) if fault == "plant.a" else None
    hidden = None if fault in (None, "plant.a") else fault
    fs, dur = case["rate_hz"], case["duration_s"]
    return truth_pair(case["kind"], case["seed"], hidden, 0, rates=(fs,), min_s=dur,
                      max_s=dur, max_samples=MAX_FILE_SAMPLES, wrong=wrong)


def signals(meas, clean, s: dict, case: dict) -> dict:
    """The samples the case's log holds: noisy and noise-free ``t``, ``u``, ``x``,
    ``alpha`` after the release transient, the counts encoder, dropped samples and time
    jitter (see the module docstring), and the truth's encoder steps.

    Returns
    -------
    dict
        ``t`` (the stamps as written), ``t_true``, ``noisy`` and ``clean`` (dicts of
        arrays), ``clean_full`` (the noise-free samples before any was dropped, at
        ``k * dt``), ``dt``, ``step`` (the encoder step per channel [rad, m]) and
        ``zero`` (the counts encoder's angle of count 0, or None).
    """
    rng = np.random.default_rng([case["seed"], 7])
    dt = 1.0 / case["rate_hz"]
    noisy = {"u": meas.u.copy(), "x": meas.x.copy(), "alpha": meas.alpha.copy()}
    true = {"u": clean.u.copy(), "x": clean.x.copy(), "alpha": clean.alpha.copy()}
    step = {"alpha": float(s["quant_alpha"]), "x": float(s["quant_x"])}
    zero = None
    if case["writer"] == "counts":
        # an encoder zeroed anywhere: count 0 at an angle that is no multiple of the
        # step; the same white noise level, quantised on that grid
        zero = float(np.pi + rng.uniform(-0.5, 0.5) * step["alpha"] + rng.uniform(-1, 1))
        e = rng.normal(0.0, s["noise_alpha"], true["alpha"].size)
        noisy["alpha"] = np.round((true["alpha"] + e - zero) / step["alpha"])
    n_hold = int(round(case["release_s"] / dt))
    if n_hold:
        th = np.arange(n_hold) * dt
        amp = float(rng.choice([-1, 1]) * rng.uniform(0.02, 0.1))
        hand = true["alpha"][0] + amp * 0.5 * (1 - np.cos(2 * np.pi * th / (n_hold * dt)))
        held = {"u": np.zeros(n_hold), "x": np.full(n_hold, true["x"][0]), "alpha": hand}
        for ch in ("u", "x", "alpha"):
            h = held[ch]
            if ch != "u":
                h_noisy = h + rng.normal(0.0, s[f"noise_{ch}"], n_hold)
                if ch == "alpha" and zero is not None:
                    h_noisy = np.round((h_noisy - zero) / step["alpha"])
                elif step[ch] > 0 and meas.measured[ch]:
                    h_noisy = step[ch] * np.round(h_noisy / step[ch])
                elif not meas.measured[ch]:
                    h_noisy = np.zeros(n_hold)
            else:
                h_noisy = h
            noisy[ch] = np.concatenate([h_noisy, noisy[ch]])
            true[ch] = np.concatenate([h if meas.measured[ch] or ch == "u" else
                                       np.zeros(n_hold), true[ch]])
    n = noisy["alpha"].size
    t_true = np.arange(n) * dt
    keep = np.ones(n, bool)
    if case["time_mode"] == "dropped":
        target = int(round(case["drop_fraction"] * n))
        while (~keep).sum() < target:
            i0 = int(rng.integers(1, n - 11))
            keep[i0:i0 + int(rng.integers(1, 11))] = False
    t = t_true.copy()
    if case["time_mode"] == "jitter":
        t = t + rng.uniform(-1, 1, n) * case["jitter"] * dt
    sel = {ch: v[keep] for ch, v in noisy.items()}
    return {"t": t[keep], "t_true": t_true[keep], "noisy": sel,
            "clean": {ch: v[keep] for ch, v in true.items()}, "clean_full": true,
            "dt": dt, "step": step, "zero": zero, "measured": dict(meas.measured)}


def _fmt(v: np.ndarray, fmt: str) -> tuple[list[str], np.ndarray]:
    """The values printed with ``fmt`` and the numbers a reader gets back from them."""
    txt = [fmt % x for x in v]
    return txt, np.array([float(x) for x in txt])


def write_log(sig: dict, case: dict, folder: Path) -> dict:
    """Write the case's log into ``folder`` as its writer does (atomically).

    Returns
    -------
    dict
        ``path``, ``columns`` (the column map ``diagnose`` needs, or None) and
        ``written`` (per signal the numbers the file holds, as a reader gets them back).
    """
    from workbench.files import atomic_write_bytes, atomic_write_text

    free = not sig["measured"]["x"]          # a free swing: no carriage data in the file
    names = ["t", "alpha"] if free else ["t", "u", "x", "alpha"]
    step = sig["step"]
    vals = {"t": sig["t"], **sig["noisy"]}
    written: dict[str, np.ndarray] = {}
    if case["writer"] == "mat":
        path = folder / f"{case['id']}.mat"
        data = {k: np.asarray(vals[k], float) for k in names}
        written = dict(data)
        lay = case["layout"]
        label = {"t": "time", "u": "Cmd", "x": "Pos", "alpha": "Theta1"}
        if lay == "vars":
            mdict, cols = data, {k: k for k in names}
        elif lay == "struct":
            mdict, cols = {"data": data}, {k: f"data.{k}" for k in names}
        else:      # Simulink "structure with time" per signal
            mdict = {label[k]: {"time": data["t"], "signals": {"values": data[k]}}
                     for k in names if k != "t"}
            cols = {"t": "Theta1.time",
                    **{k: f"{label[k]}.signals.values" for k in names if k != "t"}}
        buf = io.BytesIO()
        sio.savemat(buf, mdict, oned_as=case["oned"])
        atomic_write_bytes(path, buf.getvalue())
        return {"path": path, "columns": ",".join(f"{k}={v}" for k, v in cols.items()),
                "written": written}
    path = folder / f"{case['id']}.csv"
    d = case["decimals"]
    lines = {}
    for k in names:
        v = vals[k]
        if k == "t":
            fmt = "%.10f" if case["time_mode"] == "jitter" else f"%.{max(d or 6, 4)}f"
        elif k == "alpha" and case["writer"] == "counts":
            # counts times the scale plus the angle of count 0, as the tool computes it
            v = sig["zero"] + v * step["alpha"]
            fmt = "%.17g" if d is None else f"%.{d}f"
        else:
            fmt = f"%.{d}f" if case["writer"] == "csv" else "%.10g"
        lines[k], written[k] = _fmt(v, fmt)
    head = [FOREIGN[k] if case["header"] == "foreign" else k for k in names]
    body = "\n".join(",".join(row) for row in zip(*(lines[k] for k in names)))
    atomic_write_text(path, ",".join(head) + "\n" + body + "\n")
    cols = None
    if case["header"] == "foreign" or free:
        cols = ",".join(f"{k}={h}" for k, h in zip(names, head))
    return {"path": path, "columns": cols, "written": written}


def clean_at(sig: dict, ch: str, t: np.ndarray) -> np.ndarray:
    """The noise-free run of channel ``ch`` at the instants ``t`` [s]: a cubic spline
    (:class:`scipy.interpolate.CubicSpline`) through ``clean_full`` at ``k * dt``; at
    ``t = k * dt`` it is that sample."""
    from scipy.interpolate import CubicSpline

    v = sig["clean_full"][ch]
    return CubicSpline(np.arange(v.size) * sig["dt"], v)(np.asarray(t, float))


def truth_noise(sig: dict, written: dict) -> dict:
    """The error RMS per measured output of the values as written against the
    noise-free run at the instants their stamps give [rad, m]: white noise, the
    encoder's grid, the print's rounding and, on a jittered log, the slope times the
    stamp's error together (see :func:`_noise_read`)."""
    out = {}
    for ch in ("alpha", "x"):
        if ch in written and sig["measured"][ch]:
            e = written[ch] - clean_at(sig, ch, written["t"])
            out[ch] = float(np.sqrt(np.mean(e ** 2)))
    return out


# ------------------------------------------------------------------- the printed verdict

#: the start of a headline per outcome
HEADS = {"found": ("found ", "proposed "),
         "unexplained": ("something is missing that the library does not name",),
         "nothing_missing": ("nothing significant is missing",)}


def printed_verdict(stdout: str) -> tuple[str | None, str | None]:
    """The ``Verdict: HEADLINE`` line of diagnose's output and the indented details
    line below it (None where absent)."""
    lines = stdout.splitlines()
    for i, ln in enumerate(lines):
        if ln.startswith("Verdict: "):
            det = lines[i + 1] if i + 1 < len(lines) else ""
            return ln[len("Verdict: "):], (det[2:] if det.startswith("  ") else None)
    return None, None


def verdict_problems(stdout: str, verdict: dict) -> list[str]:
    """Where the printed verdict and the JSON's disagree, or the JSON's verdict with
    itself (an empty list: they agree).

    The printed headline is the JSON's ``headline`` and the line below it its
    ``details``; the headline begins as its ``outcome`` says; ``significant``, a
    non-empty ``missing`` and ``outcome == "found"`` go together; an ``unexplained``
    verdict says the library does not name it and never that nothing is missing;
    every finding is among ``missing``, no effect that only comes closest is.
    """
    bad = []
    head, det = printed_verdict(stdout)
    if head is None:
        return ["no 'Verdict:' line printed"]
    v = verdict
    if head != v.get("headline"):
        bad.append(f"printed headline {head!r} != JSON {v.get('headline')!r}")
    if v.get("details") and det != v["details"]:
        bad.append("printed details differ from the JSON's")
    out = v.get("outcome")
    if out not in HEADS:
        return bad + [f"outcome {out!r} not one of {sorted(HEADS)}"]
    if not str(v.get("headline", "")).startswith(HEADS[out]):
        bad.append(f"headline {v.get('headline')!r} does not say {out}")
    if not v["significant"] == bool(v["missing"]) == (out == "found"):
        bad.append(f"significant {v['significant']}, missing {v['missing']}, outcome {out}")
    if v.get("unexplained"):
        if "nothing significant is missing" in head + (det or ""):
            bad.append("unexplained, yet the print says nothing significant is missing")
        if out == "nothing_missing":
            bad.append("unexplained with outcome nothing_missing")
    if ("library does not name" in head) != bool(v.get("unexplained")):
        bad.append(f"headline {head!r} and unexplained {v.get('unexplained')} disagree")
    for f in v.get("findings", []):
        if f["name"] not in v["missing"]:
            bad.append(f"finding {f['name']} not among missing")
    for c in v.get("closest", []):
        if c["name"] in v["missing"]:
            bad.append(f"closest {c['name']} among missing")
    return bad


# ------------------------------------------------------------------------ one case

def _kept(time: np.ndarray, size: dict | None) -> np.ndarray:
    """Indices of the samples diagnose kept after its size guard (every ``factor``-th
    sample, then the span up to ``t_end``; all without a guard's action)."""
    if not size or size.get("action", "none") == "none":
        return np.arange(time.size)
    idx = np.arange(0, time.size, int(size.get("factor") or 1))
    eps = 1e-9 * max(1.0, abs(float(time[-1])))
    t0, t1 = float(size.get("t_start", time[0])), float(size.get("t_end", time[-1]))
    return idx[(time[idx] >= t0 - eps) & (time[idx] <= t1 + eps)]


def _noise_read(path: Path, columns: str | None, resample: float | None,
                sig: dict, written: dict, size: dict | None = None) -> dict:
    """The noise level and resolution per measured output of the log as the workbench
    reads it (in this process; cheap), and ``truth``: the RMS of the error of the
    samples as read (white noise, the encoder's grid, the print's rounding and the time
    stamp's error).

    A sample's error is its written value minus the noise-free run at the instant its
    stamp gives (:func:`clean_at`: a cubic spline of ``clean_full`` on ``k * dt``). A
    jittered log's values were sampled at the true instants ``k * dt`` and stamped
    ``k * dt + jitter``: read at its stamp, as every reader and every model does, each
    value is off by the slope times the jitter. That error is in the data, every model's
    residual holds it and no estimator can tell it from a sensor's noise. The earlier
    corpora's truth, the written value against the noise-free run at its true instant,
    left it out (against it the workbench's noise level of a hanging run's x at 100 Hz,
    c00-000, was 8.6 times the truth); it is kept as ``truth_true_instants``. On a log
    without jitter the two are the same.

    Without resampling the truth is the samples as written against the noise-free run
    at their stamps. A resampled log's grid sample is an interpolation of written
    samples, so its error is the written samples' error carried through the same
    interpolation (``np.interp`` of the error onto the grid). What the interpolation
    loses of the signal itself (its curvature between samples, a dropped stretch bridged
    by a line) is smooth, no sensor's noise; it is kept apart as ``with_interpolation``:
    the grid sample against the noise-free sample ``k`` (a constant shift of the whole
    time axis by the first stamp's jitter is no noise), the truth of the earlier corpora.

    The truth is taken over the samples diagnose kept after its size guard (``size``,
    the JSON's ``settings.size``): an encoder's error at rest is a constant up to half a
    step, so a log cut to its first, swinging part has another error than the whole
    (``truth_whole_log``: over every sample read)."""
    from workbench.ident.data.measurements import load_measurement
    from workbench.ident.data.noise import resolution

    m = load_measurement(path, columns=columns, resample=resample)
    out = {}
    for i, ch in enumerate(m.output_names):
        if m.measured[ch] and m.excited()[ch]:
            y = m.outputs[:, i]
            # the written values' error at their stamps, and at their true instants
            e_stamp = written[ch] - clean_at(sig, ch, written["t"])
            e_true = written[ch] - sig["clean"][ch]
            kept = _kept(m.time, size)
            extra = {}
            if resample is None:
                err, err_true = e_stamp, e_true
            else:
                err = np.interp(m.time, written["t"], e_stamp)
                err_true = np.interp(m.time, written["t"], e_true)
                k = np.round((m.time - m.time[0]) / sig["dt"]).astype(int)
                extra["with_interpolation"] = float(np.sqrt(np.mean(
                    (y - sig["clean_full"][ch][k])[kept] ** 2)))
            out[ch] = {"noise": m.noise_std(ch), **resolution(y).to_dict(),
                       "truth": float(np.sqrt(np.mean(err[kept] ** 2))),
                       "truth_whole_log": float(np.sqrt(np.mean(err ** 2))),
                       "truth_true_instants": float(np.sqrt(np.mean(err_true[kept] ** 2))),
                       **extra}
    return out


def _oracle(clean, model, s: dict, size: dict | None) -> dict:
    """The oracle on the noise-free run's part that diagnose used (its first
    ``samples_after`` samples of the same span, without the release transient)."""
    from workbench.studies.truth import effect_trace

    if size and size.get("action", "none") != "none":
        t1 = float(size["t_end"]) - float(size["t_start"])
        clean = clean.window(float(clean.time[0]), float(clean.time[0]) + t1)
    return effect_trace(clean, model, s)


def run_case(case: dict, folder: str, max_samples: int, max_steps: int,
             candidates: list[str] | None = None, oracle: bool = True) -> dict:
    """Make one case's log in ``folder``, run ``workbench diagnose`` on it and record
    everything (see the module docstring); a failure of any stage is recorded, never
    raised (a failure of this script itself as status ``runner error``, with its
    traceback)."""
    try:
        return _run_case(case, folder, max_samples, max_steps, candidates, oracle)
    except Exception:   # noqa: BLE001 - a case that breaks the runner is counted, not lost
        import traceback

        return {**case, "status": "runner error", "error": traceback.format_exc()[-3000:]}


def _run_case(case, folder, max_samples, max_steps, candidates, oracle) -> dict:
    from workbench.errors import WorkbenchError
    from workbench.studies.truth import sensor_noise

    t0 = time.perf_counter()
    stage = {"start": time.process_time()}
    rec = dict(case)
    try:
        meas, clean, model, truth, s = simulate(case)
    except WorkbenchError as exc:
        # the simulated rig lost the pendulum, or cannot simulate the fault at this
        # rate (a dead time beyond its command buffer): there is no log
        rec.update(status="no log", error=f"{type(exc).__name__}: {exc}")
        return rec
    stage["simulate"] = time.process_time()
    sig = signals(meas, clean, s, case)
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    log = write_log(sig, case, out)
    mfile = model.save(out / f"{case['id']}-model.toml", overwrite=True)
    stage["write"] = time.process_time()
    hidden = {k: truth.effects[k] for k in truth.effects if k not in model.effects}
    rec["truth"] = {
        "hidden": hidden, "a": truth.plant["a"], "a_model": model.plant["a"],
        "noise_rms": truth_noise(sig, log["written"]), "nominal_noise": sensor_noise(s),
        "white_noise": {"alpha": s["noise_alpha"], "x": s["noise_x"]},
        "step": sig["step"], "counts": s["counts"], "zero": sig["zero"],
        "printed": (10.0 ** -case["decimals"] if case["decimals"] is not None else 0.0)}
    rec.update(samples_file=int(sig["t"].size), file=log["path"].name,
               columns=log["columns"])
    base = ["workbench", "diagnose", log["path"].name, "--params", mfile.name,
            "--max-steps", str(max_steps), "--max-samples", str(max_samples),
            *DIAGNOSE_ARGS]
    if log["columns"]:
        base += ["--columns", log["columns"]]
    if candidates:
        base += ["--candidates", *candidates]
    jfile = out / f"{case['id']}-diagnose.json"
    resample = None
    attempts = []
    cpu = 0.0
    for _ in range(2):
        cmd = base + (["--resample", f"{1.0 / case['rate_hz']:g}"] if resample else []) \
            + ["--json", jfile.name, "--force"]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        p = subprocess.run([sys.executable, "-c", CONSOLE, *cmd[1:]], cwd=out,
                           capture_output=True, text=True,
                           env={**os.environ, "WORKBENCH_TRACEBACK": "1"})
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu += (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        attempts.append({"command": shlex.join(cmd), "exit": p.returncode,
                         "stderr": p.stderr[-4000:]})
        if (p.returncode == EXIT_USAGE and resample is None
                and RESAMPLE_HINT in p.stderr):
            resample = 1.0 / case["rate_hz"]
            continue
        break
    rec.update(command=attempts[-1]["command"], exit=p.returncode,
               refused_first=attempts[0]["stderr"].strip() if len(attempts) > 1 else None,
               resampled=resample is not None, cpu_s=cpu)
    err = p.stderr
    rec["internal_error"] = bool("internal error" in err or "Traceback" in err
                                 or p.returncode not in (0, EXIT_USAGE))
    rec["traceback"] = err[err.index("Traceback"):][-3000:] if "Traceback" in err else None
    stage["diagnose"] = time.process_time()
    rec["error"] = err.strip()[-1000:] if p.returncode != 0 else None
    j = None
    if p.returncode == 0 and jfile.exists():
        j = json.loads(jfile.read_text())
    try:
        rec["read"] = _noise_read(log["path"], log["columns"], resample, sig, log["written"],
                                  j["settings"]["size"] if j is not None else None)
    except Exception as exc:   # noqa: BLE001 - recorded, as diagnose's own refusal is
        rec["read"] = {"error": f"{type(exc).__name__}: {exc}"}
    stage["read"] = time.process_time()
    rec["status"] = "ok" if j is not None else ("refused" if p.returncode == EXIT_USAGE
                                                else "error")
    if j is not None:
        v = j["verdict"]
        rec["verdict"] = {k: v.get(k) for k in ("outcome", "headline", "missing",
                                                  "unexplained", "significant")}
        rec["verdict"]["findings"] = v.get("findings", [])
        rec["verdict"]["closest"] = [c.get("name") for c in v.get("closest", [])]
        rec["printed_headline"] = printed_verdict(p.stdout)[0]
        rec["disagreements"] = verdict_problems(p.stdout, v)
        rec["agree"] = not rec["disagreements"]
        rec["noise"] = dict(j["initial"]["residuals"]["noise_std"])
        rec["size"] = {k: j["settings"]["size"].get(k) for k in
                       ("action", "factor", "samples_before", "samples_after",
                        "rate_after_hz", "t_start", "t_end")}
        rec["horizon"] = j["horizon"]["kind"]
        rec["missing"] = list(v["missing"])
        rec["unexplained"] = bool(v["unexplained"])
        rec["findings"] = v.get("findings", [])
    else:
        rec["noise"] = {ch: r["noise"] for ch, r in rec["read"].items()
                        if isinstance(r, dict)}
    # the truth of the log as diagnose reads it (resampled: interpolation changes it)
    tn = {ch: r["truth"] for ch, r in rec["read"].items() if isinstance(r, dict)}
    rec["truth"]["noise_rms_read"] = tn
    rec["noise_ratio"] = {ch: rec["noise"][ch] / tn[ch] for ch in tn
                          if ch in rec["noise"] and tn[ch] > 0}
    ts = rec["truth"]["noise_rms"]
    rec["noise_ratio_written"] = {ch: rec["noise"][ch] / ts[ch] for ch in ts
                                  if ch in rec["noise"] and ts[ch] > 0}
    rec["noise_ok"] = bool(rec["noise_ratio"]) and all(
        abs(r - 1.0) <= NOISE_TOL for r in rec["noise_ratio"].values())
    rec["step_ratio"] = {}
    for ch, r in rec["read"].items():
        if isinstance(r, dict):
            expect = max(sig["step"][ch], rec["truth"]["printed"])
            rec["step_ratio"][ch] = r["step"] / expect if expect > 0 else None
    if rec["status"] == "ok":
        f = case["fault"]
        rec["false_discovery"] = bool(rec["missing"]) if f is None else \
            CAL.named_else(rec, f)
        rec["detected"] = None if f is None else CAL.found(rec, f)
        if f is not None and oracle:
            try:
                rec["oracle"] = _oracle(clean, model, s, rec.get("size"))
            except Exception as exc:   # noqa: BLE001 - the oracle is advice, recorded
                rec["oracle"] = {"error": f"{type(exc).__name__}: {exc}", "excited": True}
    stage["oracle"] = time.process_time()
    names = list(stage)
    # this process's CPU time per stage (diagnose's own is cpu_s) [s]
    rec["stage_cpu_s"] = {b: stage[b] - stage[a] for a, b in zip(names[:-1], names[1:])}
    if case.get("keep") is False:
        for q in (log["path"], mfile, jfile):
            q.unlink(missing_ok=True)
    rec["wall_s"] = time.perf_counter() - t0
    return rec


# ----------------------------------------------------------------------- summaries

def _bound(k: int, n: int) -> float | None:
    return None if n == 0 else CAL.cp_bound(k, n, upper=True)


def _share(rs: list[dict], key) -> dict:
    k = sum(bool(key(r)) for r in rs)
    return {"k": k, "n": len(rs), "rate": k / len(rs) if rs else None}


def summarise(records: list[dict]) -> dict:
    """The corpus's tables: per part (``tuning``, ``held_out``) and kind the counts,
    false discoveries with their one-sided 95 % upper bound, detection, noise accuracy,
    print/JSON disagreements and internal errors; per variant the same counts pooled
    over the kinds; and the failing cases by id.

    Returns
    -------
    dict
        ``parts``: {part: [row per kind and "all"]}, ``variants``: {part: [row per
        variant value]}, ``failures``: lists of case ids per kind of failure.
    """
    out = {"parts": {}, "variants": {}, "failures": {}}
    for part, sel in (("tuning", False), ("held_out", True)):
        mine = [r for r in records if r["held_out"] == sel]
        rows = []
        for g in [*GROUPS, "all"]:
            rs = [r for r in mine if g == "all" or r["group"] == g]
            rows.append({"kind": g, **_counts(rs)})
        out["parts"][part] = rows
        vrows = []
        for name, key in VARIANTS:
            vals = sorted({key(r) for r in mine}, key=str)
            for val in vals:
                rs = [r for r in mine if key(r) == val]
                vrows.append({"variant": name, "value": val, **_counts(rs)})
        out["variants"][part] = vrows
    ok = [r for r in records if r.get("status") == "ok"]
    out["failures"] = {
        "internal_error": [r["id"] for r in records if r.get("internal_error")],
        "no_log": [r["id"] for r in records if r.get("status") == "no log"],
        "runner_error": [r["id"] for r in records if r.get("status") == "runner error"],
        "refused": [r["id"] for r in records if r.get("status") == "refused"],
        "noise_outside_10pct": [r["id"] for r in records
                                if r.get("noise_ratio") and not r.get("noise_ok")],
        "false_discovery": [r["id"] for r in ok if r.get("false_discovery")],
        "unexplained_on_null": [r["id"] for r in ok if r["fault"] is None
                                and r.get("unexplained")],
        "not_detected": [r["id"] for r in ok if r["fault"] is not None
                         and not r.get("detected")],
        "print_json_disagree": [r["id"] for r in ok if not r.get("agree")]}
    return out


def _counts(rs: list[dict]) -> dict:
    ok = [r for r in rs if r.get("status") == "ok"]
    null = [r for r in ok if r["fault"] is None]
    fault = [r for r in ok if r["fault"] is not None]
    # the oracle's verdict where it ran (--no-oracle: not judged, None)
    judged = any("oracle" in r for r in fault)
    exc = [r for r in fault if r.get("oracle", {}).get("excited", True)]
    fd = _share(null, lambda r: r["false_discovery"])
    noise = [r for r in rs if r.get("noise_ratio")]
    chans = [(r, ch) for r in noise for ch in r["noise_ratio"]]
    ratios = [r["noise_ratio"][ch] for r, ch in chans]
    return {"cases": len(rs), "diagnosed": len(ok),
            "internal_errors": sum(bool(r.get("internal_error")) for r in rs),
            "refused": sum(r.get("status") == "refused" for r in rs),
            "no_log": sum(r.get("status") == "no log" for r in rs),
            "resampled": sum(bool(r.get("resampled")) for r in rs),
            "null": len(null), "fd": fd["k"], "fd_bound": _bound(fd["k"], fd["n"]),
            "unexplained_null": sum(bool(r.get("unexplained")) for r in null),
            "faulty": len(fault),
            "detected": sum(bool(r["detected"]) for r in fault),
            "excited": len(exc) if judged else None,
            "detected_excited": sum(bool(r["detected"]) for r in exc) if judged else None,
            "wrong_named": sum(bool(r["false_discovery"]) for r in fault),
            "channels": len(chans),
            "noise_within": sum(abs(x - 1.0) <= NOISE_TOL for x in ratios),
            "noise_ratio": [min(ratios), max(ratios)] if ratios else [],
            "disagree": sum(not r.get("agree") for r in ok),
            "cpu_s": float(sum(r.get("cpu_s", 0.0) for r in rs))}


def _band(v: float, edges: tuple, unit: str) -> str:
    for lo, hi in zip(edges[:-1], edges[1:]):
        if lo <= v < hi:
            return f"{lo:g}-{hi:g} {unit}"
    return f">= {edges[-1]:g} {unit}"


#: the variant columns of the tables: a name and the value of a case
VARIANTS = (
    ("writer", lambda r: r["writer"] + (f" %.{r['decimals']}f" if r["decimals"] is not None
                                        else " full" if r["writer"] == "counts" else "")),
    ("mat layout", lambda r: f"{r['layout']} ({r['oned']})" if r["writer"] == "mat" else "-"),
    ("header", lambda r: r["header"] or "-"),
    ("time axis", lambda r: r["time_mode"] + (" (resampled)" if r.get("resampled") else "")),
    ("rate", lambda r: f"{r['rate_hz']:g} Hz"),
    ("duration", lambda r: _band(r["duration_s"], (0, 10, 30, 100, 301), "s")),
    ("release", lambda r: "held 0.1-0.3 s" if r["release_s"] else "free from t = 0"),
    ("fault", lambda r: r["fault"] or "null"),
)


def table(summary: dict) -> str:
    """The corpus's tables as plain text (per part: kinds, then variants; the failing
    cases)."""
    from workbench.files import format_table

    def cells(r):
        b = r["fd_bound"]
        lo_hi = r["noise_ratio"]
        return {"cases": str(r["cases"]), "errors": str(r["internal_errors"]),
                "refused": str(r["refused"]), "no log": str(r["no_log"]),
                "false disc.": f"{r['fd']} / {r['null']}",
                "bound": "-" if b is None else f"<= {100 * b:.1f} %",
                "unexpl. null": str(r["unexplained_null"]),
                "detected": f"{r['detected']} / {r['faulty']}",
                "det. excited": "-" if r["excited"] is None else
                f"{r['detected_excited']} / {r['excited']}",
                "wrong named": str(r["wrong_named"]),
                "noise in 10 %": f"{r['noise_within']} / {r['channels']}",
                "noise ratio": "..".join(f"{x:.3g}" for x in lo_hi),
                "print != JSON": str(r["disagree"]),
                "cpu min": f"{r['cpu_s'] / 60:.1f}"}

    cols = ["cases", "errors", "refused", "no log", "false disc.", "bound", "unexpl. null",
            "detected", "det. excited", "wrong named", "noise in 10 %", "noise ratio",
            "print != JSON", "cpu min"]
    txt = []
    for part in summary["parts"]:
        txt.append(f"{part}:")
        txt.append(format_table([{"kind": r["kind"], **cells(r)}
                                 for r in summary["parts"][part]], ["kind", *cols]))
        txt.append(format_table([{"variant": r["variant"], "value": r["value"], **cells(r)}
                                 for r in summary["variants"][part]],
                                ["variant", "value", *cols]))
        txt.append("")
    for k, ids in summary["failures"].items():
        txt.append(f"{k}: {', '.join(ids) if ids else 'none'}")
    return "\n".join(txt)


# ----------------------------------------------------------------------------- main

def _progress(r: dict, i: int, n: int) -> None:
    nr = " ".join(f"{ch} x{v:.3f}" for ch, v in (r.get("noise_ratio") or {}).items())
    print(f"[{i}/{n}] {r['id']} {r['group']:9s} {str(r['fault']):21s} {r['writer']:6s} "
          f"{r['time_mode']:7s} {r['rate_hz']:>6g} Hz {r['duration_s']:6.1f} s: "
          f"{r.get('status')} exit {r.get('exit')} "
          f"{(r.get('verdict') or {}).get('headline', r.get('error') or '')!s:.70}"
          f" noise {nr} ({r.get('cpu_s', 0):.0f} s cpu)", flush=True)


def heading(study: dict) -> str:
    """The tables' first line: what was run."""
    a = study["settings"]
    return (f"foreign-log corpus (seed {a['seed']}; {len(study['cases'])} of "
            f"{study['planned_cases']} cases, {sum(c['held_out'] for c in study['cases'])} "
            f"held out; diagnose --auto --max-steps {a['max_steps']} --max-samples "
            f"{a['max_samples']}; {study['cpu_s'] / 60:.1f} min diagnose CPU, "
            f"{study['wall_s'] / 60:.1f} min wall on {a['workers']} worker(s); commit "
            f"{a['commit']})")


def _write(out: Path, study: dict) -> int:
    from workbench.files import write_study

    study["summary"] = summarise(study["cases"])
    text = heading(study) + "\n\n" + table(study["summary"])
    print("\n" + text)
    md, js = write_study(out, "```\n" + text + "\n```", study)
    print(f"wrote {js} and {md}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=90, help="cases in the corpus")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--held-out", type=float, default=0.3,
                    help="share of the cases held out (never used for tuning)")
    ap.add_argument("--max-samples", type=int, default=2000,
                    help="diagnose --max-samples (the size guard's budget)")
    ap.add_argument("--max-steps", type=int, default=2, help="diagnose --max-steps")
    ap.add_argument("--candidates", nargs="+", default=None,
                    help="diagnose --candidates (default: the whole library)")
    ap.add_argument("--no-oracle", action="store_true",
                    help="skip the oracle on the noise-free runs of faulty cases")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="tiny cases (4 s at 200 Hz)")
    ap.add_argument("--only", nargs="+", default=None, metavar="ID",
                    help="run only these cases of the plan")
    ap.add_argument("--budget-min", type=float, default=None,
                    help="start no case after this many minutes")
    ap.add_argument("--keep", default=None, metavar="DIR",
                    help="keep the case files (logs, models, diagnose JSON) in DIR")
    ap.add_argument("--out", default="reports/foreign-corpus")
    ap.add_argument("--from-json", default=None, metavar="FILE",
                    help="make the tables again from a study's cases (nothing is run)")
    ap.add_argument("--force", action="store_true", help="replace the study at --out")
    args = ap.parse_args(argv)
    command = shlex.join(["python", "analyses/foreign_corpus.py",
                          *(sys.argv[1:] if argv is None else argv)])
    out = Path(args.out)
    for f in (out.with_suffix(".json"), out.with_suffix(".md")):
        if f.exists() and not args.force and not (
                args.from_json and f.resolve() == Path(args.from_json).resolve()):
            ap.error(f"--out {args.out}: {f} exists (an earlier study); expected another "
                     f"--out, or --force to replace it")
    if args.from_json:
        study = json.loads(Path(args.from_json).read_text())
        study.pop("summary", None)
        return _write(out, study)
    for nm in ("cases", "max_samples", "max_steps", "workers"):
        if getattr(args, nm) < 1:
            ap.error(f"--{nm.replace('_', '-')} = {getattr(args, nm)}; expected >= 1")
    try:
        cases = plan(args.cases, args.seed, args.held_out, quick=args.quick)
    except ValueError as exc:
        ap.error(str(exc))
    planned = len(cases)
    if args.only:
        unknown = sorted(set(args.only) - {c["id"] for c in cases})
        if unknown:
            ap.error(f"--only {' '.join(unknown)}: not among the plan's cases "
                     f"({cases[0]['id']}..{cases[-1]['id']})")
        cases = [c for c in cases if c["id"] in set(args.only)]
    from workbench.provenance import git_commit

    commit = git_commit(dirty=True)
    tmp = None
    if args.keep:
        folder = Path(args.keep)
    else:
        tmp = tempfile.mkdtemp(prefix="foreign-corpus-")
        folder = Path(tmp)
        cases = [{**c, "keep": False} for c in cases]
    kw = dict(max_samples=args.max_samples, max_steps=args.max_steps,
              candidates=args.candidates, oracle=not args.no_oracle)
    print(f"{len(cases)} cases on {args.workers} worker(s), seed {args.seed}, files in "
          f"{folder}", flush=True)
    t0 = time.perf_counter()
    budget = args.budget_min * 60 if args.budget_min else float("inf")
    records = []
    try:
        if args.workers == 1:
            for c in cases:
                if time.perf_counter() - t0 > budget:
                    break
                records.append(run_case(c, str(folder / c["id"]), **kw))
                _progress(records[-1], len(records), len(cases))
        else:
            with ProcessPoolExecutor(args.workers) as ex:
                futs = [ex.submit(run_case, c, str(folder / c["id"]), **kw) for c in cases]
                for f in as_completed(futs):
                    if f.cancelled():
                        continue
                    try:
                        records.append(f.result())
                    except Exception as exc:   # noqa: BLE001 - e.g. a worker that died
                        print(f"a case failed in its worker: {type(exc).__name__}: {exc}",
                              flush=True)
                        continue
                    _progress(records[-1], len(records), len(cases))
                    if time.perf_counter() - t0 > budget:
                        for g in futs:
                            g.cancel()
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    for r in records:
        r.pop("keep", None)
        r["commit"] = commit
    records.sort(key=lambda r: r["id"])
    study = {"study": "foreign_corpus",
             "settings": {**{k: v for k, v in vars(args).items()
                             if k not in ("force", "from_json", "keep")},
                          "commit": commit, "command": command,
                          "diagnose_args": list(DIAGNOSE_ARGS)},
             "planned_cases": planned, "wall_s": time.perf_counter() - t0,
             "cpu_s": float(sum(r.get("cpu_s", 0.0) for r in records)),
             "cases": records}
    return _write(out, study)


if __name__ == "__main__":
    raise SystemExit(main())
