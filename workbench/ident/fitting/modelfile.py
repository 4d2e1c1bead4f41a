"""The model file a command writes, and the model in words.

A written model is the model that was diagnosed, nothing else: its effects (an empty
``[effects]`` table when it has none, :meth:`~workbench.model.params.Parameters.to_toml`),
its fitted values, and in ``[sim]`` the sensors of the run it was fitted to (the
measured noise level and encoder step of each measured channel, so that ``workbench
simulate`` with the written file makes runs with the measured sensors).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from workbench.files import format_table
from workbench.ident.data.measurements import Measurement
from workbench.ident.data.noise import noise_level, quantisation_step
from workbench.ident.fitting.problem import FitResult
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.model.params import FIELDS, Parameters

#: units of the first four states (the initial state of a fit)
STATE_UNITS = {"alpha": "rad", "alpha_dot": "rad/s", "x": "m", "x_dot": "m/s"}


def measured_sensors(meas: Measurement) -> dict[str, float]:
    """The ``[sim]`` values of the sensors that recorded ``meas``.

    Per measured channel (alpha always; x when the run has a measured carriage
    position): the encoder step ``quant_<ch>`` (the grid every sample lies on,
    :func:`~workbench.ident.data.noise.quantisation_step`, 0 when not quantised) and the
    white noise ``noise_std_<ch>``: the channel's noise level
    (:func:`~workbench.ident.data.noise.noise_level`, which on quantised data holds the
    quantisation error ``q / sqrt(12)`` too) with the quantisation part removed,
    ``sqrt(max(level^2 - q^2 / 12, 0))``.

    Parameters
    ----------
    meas : Measurement

    Returns
    -------
    dict of str to float
        ``[sim]`` keys (``noise_std_alpha``, ``quant_alpha``, and for a measured x
        ``noise_std_x``, ``quant_x``) to values [rad, m].
    """
    out = {}
    for ch in ("alpha", "x"):
        if ch == "x" and not meas.measured.get("x", True):
            continue
        y = meas.outputs[:, meas.output_names.index(ch)]
        # nine digits: a step read back from a text file is 9.99999999998e-06, not 1e-05
        q = float(f"{quantisation_step(y):.9g}")
        level = noise_level(y)
        out[f"quant_{ch}"] = float(q)
        white = level ** 2 - q ** 2 / 12.0
        # at the floor q / sqrt(12) the white part is below what the data resolve: 0
        out[f"noise_std_{ch}"] = float(np.sqrt(white)) if white > 1e-6 * level ** 2 else 0.0
    return out


def with_measured_sensors(params: Parameters, meas: Measurement) -> Parameters:
    """A copy of ``params`` whose ``[sim]`` holds the sensors of ``meas``
    (:func:`measured_sensors`; a channel the run does not measure keeps its value).

    Parameters
    ----------
    params : Parameters
    meas : Measurement

    Returns
    -------
    Parameters
    """
    out = params.copy()
    src = f"measured on {meas.source}"
    for key, val in measured_sensors(meas).items():
        out.sim[key] = val
        out.source[f"sim.{key}"] = src
    out.validate()
    return out


def _unit(name: str, library: EffectLibrary = DEFAULT_LIBRARY) -> str:
    if "." in name:
        eff, pn = name.split(".", 1)
        try:
            return next(ps.unit for ps in library.get(eff).params if ps.name == pn)
        except Exception:   # noqa: BLE001 - an effect the library no longer knows
            return ""
    return next((f.unit for f in FIELDS if f.section == "plant" and f.key == name), "")


def _num(v: float) -> str:
    return f"{v:.6g}"


def _nums(v: float, lo: float, hi: float) -> tuple[str, str, str]:
    """A value and its interval ends rounded to one decimal place: that of the second
    significant digit of the interval's width (at most six significant digits of the
    largest, at least two of the value). Digits beyond what the data determine say nothing. Fixed-point down to six
    decimals, scientific below. Without a usable interval (an end not finite, zero
    width), each as :func:`_num`."""
    width = hi - lo
    if not (np.isfinite(width) and width > 0 and np.isfinite(v)):
        return _num(v), _num(lo), _num(hi)
    mag = int(np.floor(np.log10(max(abs(v), abs(lo), abs(hi)))))
    place = max(int(np.floor(np.log10(width))) - 1, mag - 5)
    if v != 0:          # the value itself keeps two significant digits
        place = min(place, int(np.floor(np.log10(abs(v)))) - 1)
    if place >= -6:
        dec = max(0, -place)
        return tuple(f"{round(x, dec) + 0.0:.{dec}f}" for x in (v, lo, hi))
    return tuple(f"{x:.{mag - place}e}" for x in (v, lo, hi))


def model_table(params: Parameters, fit: FitResult,
                intervals: Mapping[str, Mapping[str, Any]] | None = None) -> str:
    """The model as a table: every identifiable value (``plant.g``, ``plant.a``,
    ``plant.m``, ``plant.T1`` and each effect's parameters) with its 95 % interval where
    ``fit`` estimated it ("as given" otherwise), then the initial state.

    Parameters
    ----------
    params : Parameters
        The model (e.g. :attr:`~workbench.ident.search.diagnose.DiagnoseResult.params_final`).
    fit : FitResult
        The fit that produced it (its free quantities, values and ``ci95``).
    intervals : mapping, optional
        Per estimated quantity its interval as
        :meth:`~workbench.ident.search.diagnose.DiagnoseResult.final_parameters` gives it
        (``value``, ``ci95`` or None, ``interval``: the method, ``bounded``: whether the
        data limit each end); replaces the fit's Wald intervals, and the table gains the
        column ``interval``. An end the data do not limit reads ``unbounded``.

    Returns
    -------
    str
        Text lines: the table of values, then ``initial state: ...`` (the estimated
        states with their 95 % intervals; on a k-step-prediction fit each window's state
        is estimated from its own data and no single initial state exists).
    """
    est = {nm: (float(v), (float(a), float(b)), "wald")
           for nm, v, (a, b) in zip(fit.names, fit.values, fit.ci95)}
    ends = {}
    for nm, d in (intervals or {}).items():
        ci = d.get("ci95")
        est[nm] = (float(d["value"]), None if ci is None else (float(ci[0]), float(ci[1])),
                   str(d.get("interval", "wald")))
        ends[nm] = list(d.get("bounded", [True, True]))
    rows = []

    def row(label, key, value):
        method = ""
        if key in est:
            v, ab, method = est[key]
            if ab is None:
                ci, vs = "none", _num(v)
            else:
                lo_ok, hi_ok = ends.get(key, [True, True])
                vs, a, b = _nums(v, *ab) if lo_ok and hi_ok else (_num(v), *map(_num, ab))
                ci = f"[{a if lo_ok else 'unbounded'}, {b if hi_ok else 'unbounded'}]"
        else:
            vs, ci = _num(value), "as given"
        rows.append({"parameter": label, "value": vs, "95 % interval": ci,
                     "unit": _unit(key), "interval": method})

    for k in ("g", "a", "m", "T1"):
        row(f"plant.{k}", k, params.plant[k])
    for eff, table in params.effects.items():
        for pn, v in table.items():
            row(f"{eff}.{pn}", f"{eff}.{pn}", v)
    cols = ["parameter", "value", "95 % interval", "unit"] + (["interval"] if intervals else [])
    text = format_table(rows, cols)
    x0 = [nm for nm in fit.names if nm.startswith("x0.")]
    if x0:
        parts = []
        for nm in x0:
            v, (a, b), _ = est[nm]
            s = nm[3:]
            vs, a_s, b_s = _nums(v, a, b)
            parts.append(f"{s} = {vs} [{a_s}, {b_s}] {STATE_UNITS.get(s, '')}"
                         .rstrip())
        text += "\ninitial state (95 % intervals): " + ", ".join(parts)
    else:
        text += ("\ninitial state: estimated per prediction window from its own data "
                 "(k-step prediction)")
    return text


def sensors_line(params: Parameters) -> str:
    """The ``[sim]`` sensors of ``params`` in one line.

    Parameters
    ----------
    params : Parameters

    Returns
    -------
    str
    """
    s = params.sim
    return (f"sensors [sim]: alpha noise {_num(s['noise_std_alpha'])} rad, encoder step "
            f"{_num(s['quant_alpha'])} rad; x noise {_num(s['noise_std_x'])} m, step "
            f"{_num(s['quant_x'])} m")


__all__ = ["STATE_UNITS", "measured_sensors", "model_table", "sensors_line",
           "with_measured_sensors"]
