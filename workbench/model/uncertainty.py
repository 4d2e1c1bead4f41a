"""Parameter uncertainty of the truth plant: the ``[uncertainty]`` table of a parameter file.

Per uncertain parameter a distribution and its spread, in the parameter's own unit::

    [uncertainty]
    a = {normal = 0.01}                 # standard deviation [m] about the set's value
    T1 = {uniform = [0.04, 0.06]}       # bounds [s]
    [uncertainty.joint_coulomb]
    m_R0 = {normal = 0.002}             # an effect parameter [N m]

Plant parameters ``g, a, m, T1`` (those that enter the plant; the controller and the
observer keep the set's values) and the parameters of the set's effects may be
uncertain. A normal draw outside the parameter's admissible range (e.g. a negative
friction) is drawn again (a normal truncated to the range); a uniform interval must lie
inside the range. :func:`sample` draws one truth plant from a seeded generator.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from workbench.errors import ParameterError
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.model.ranges import PLAUSIBLE

#: Plant parameters that may be uncertain (they enter the truth plant).
PLANT_KEYS: tuple[str, ...] = ("g", "a", "m", "T1")
DISTRIBUTIONS: tuple[str, ...] = ("normal", "uniform")


def _number(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParameterError(f"uncertainty.{name}: {v!r} must be a number")
    v = float(v)
    if not math.isfinite(v):
        raise ParameterError(f"uncertainty.{name}: {v!r} must be finite")
    return v


def admissible_range(key: str, library: EffectLibrary = DEFAULT_LIBRARY) -> tuple[float, float]:
    """Admissible (lo, hi) of an uncertain key: a plant key or an ``effect.param``.

    Parameters
    ----------
    key : str
        A plant key of :data:`PLANT_KEYS` (its plausible range,
        :data:`~workbench.model.ranges.PLAUSIBLE`) or ``"<effect>.<param>"`` (the bounds of
        :class:`~workbench.model.params.EffectParamSpec`).
    library : EffectLibrary
        Where the effect is looked up.

    Returns
    -------
    (float, float)
    """
    if "." in key:
        en, pn = key.split(".", 1)
        ps = {p.name: p for p in library.get(en).params}[pn]
        return float(ps.lower), float(ps.upper)
    lo, hi = PLAUSIBLE[f"plant.{key}"]
    return float(lo), float(hi)


def _one(params, key: str, spec: Any) -> dict[str, Any]:
    if not isinstance(spec, Mapping) or len(spec) != 1:
        raise ParameterError(f"uncertainty.{key} = {spec!r}: expected one distribution, e.g. "
                             f"{{normal = 0.01}} or {{uniform = [0.04, 0.06]}}")
    (dist, val), = spec.items()
    if dist not in DISTRIBUTIONS:
        raise ParameterError(f"uncertainty.{key}: unknown distribution {dist!r}; expected one "
                             f"of {list(DISTRIBUTIONS)}")
    lo, hi = admissible_range(key, params.library)
    if dist == "normal":
        sd = _number(f"{key}.normal", val)
        if sd < 0:
            raise ParameterError(f"uncertainty.{key}: normal spread {sd!r} is negative; "
                                 "expected a standard deviation >= 0")
        if math.isfinite(hi - lo) and sd > hi - lo:
            # wider than the range, the truncated normal is no normal and almost every draw
            # falls outside (a std of 1e300 leaves none)
            raise ParameterError(f"uncertainty.{key}: normal spread {sd!r} is wider than the "
                                 f"admissible range of {key} [{lo:g}, {hi:g}]; expected a "
                                 f"standard deviation in [0, {hi - lo:g}]")
        return {"dist": "normal", "std": sd}
    if not isinstance(val, (list, tuple)) or len(val) != 2:
        raise ParameterError(f"uncertainty.{key}: uniform = {val!r}; expected [low, high]")
    a, b = (_number(f"{key}.uniform", v) for v in val)
    if not a <= b:
        raise ParameterError(f"uncertainty.{key}: uniform = [{a!r}, {b!r}] has a negative "
                             "spread; expected low <= high")
    if a < lo or b > hi:
        raise ParameterError(f"uncertainty.{key}: uniform = [{a!r}, {b!r}] leaves the "
                             f"admissible range of {key} [{lo:g}, {hi:g}]")
    return {"dist": "uniform", "low": a, "high": b}


def check_uncertainty(table: Any, params: Any,
                      origin: str = "mapping") -> dict[str, dict[str, Any]]:
    """Validate an ``[uncertainty]`` table against a parameter set.

    Returns
    -------
    dict
        ``{key: {"dist": ..., ...}}`` with keys ``"a"`` or ``"joint_coulomb.m_R0"``.

    Raises
    ------
    ParameterError
        Not a table, an unknown parameter or effect (or one the set does not have), an
        unknown distribution, a negative spread, a uniform interval outside the range.
    """
    if not isinstance(table, Mapping):
        raise ParameterError(f"[uncertainty] in {origin} must be a table, got {table!r}")
    out: dict[str, dict[str, Any]] = {}
    for key, spec in table.items():
        if key in PLANT_KEYS:
            out[key] = _one(params, key, spec)
        elif key in params.effects and isinstance(spec, Mapping) \
                and all(isinstance(v, Mapping) for v in spec.values()):
            for pn, s in spec.items():
                if pn not in params.effects[key]:
                    raise ParameterError(
                        f"uncertainty.{key}.{pn}: {key} has no parameter {pn!r}; it has "
                        f"{sorted(params.effects[key])}")
                out[f"{key}.{pn}"] = _one(params, f"{key}.{pn}", s)
        else:
            raise ParameterError(
                f"uncertainty.{key} in {origin}: unknown uncertain parameter {key!r}; expected "
                f"a plant parameter {list(PLANT_KEYS)} or a table named after one of the "
                f"set's effects {sorted(params.effects)}")
    return out


def _draw(rng: np.random.Generator, nominal: float, spec: dict, lo: float, hi: float,
          key: str) -> float:
    if spec["dist"] == "uniform":
        return float(rng.uniform(spec["low"], spec["high"]))
    for _ in range(1000):
        v = float(nominal + spec["std"] * rng.standard_normal())
        if lo <= v <= hi:
            return v
    raise ParameterError(f"uncertainty.{key}: 1000 normal draws about {nominal!r} with std "
                         f"{spec['std']!r} all left the admissible range [{lo:g}, {hi:g}]")


def sample(params: Any, uncertainty: dict[str, dict[str, Any]],
           rng: np.random.Generator) -> tuple[Any, dict[str, float]]:
    """One truth parameter set drawn from the uncertainty (keys in sorted order).

    Returns
    -------
    (Parameters, dict)
        The drawn set and the drawn values by key.
    """
    out = params.copy()
    drawn = {}
    for key in sorted(uncertainty):
        lo, hi = admissible_range(key, params.library)
        if "." in key:
            en, pn = key.split(".", 1)
            v = _draw(rng, params.effects[en][pn], uncertainty[key], lo, hi, key)
            out.effects[en][pn] = v
        else:
            v = _draw(rng, params.plant[key], uncertainty[key], lo, hi, key)
            out.plant[key] = v
        drawn[key] = v
    out.validate()
    return out, drawn


def to_toml_lines(uncertainty: dict[str, dict[str, Any]]) -> list[str]:
    """The ``[uncertainty]`` table as TOML lines (empty list for none)."""
    if not uncertainty:
        return []

    def fmt(s):
        return (f"{{normal = {s['std']!r}}}" if s["dist"] == "normal"
                else f"{{uniform = [{s['low']!r}, {s['high']!r}]}}")

    lines = ["[uncertainty]"]
    lines += [f"{k} = {fmt(s)}" for k, s in sorted(uncertainty.items()) if "." not in k]
    effs = sorted({k.split(".", 1)[0] for k in uncertainty if "." in k})
    for en in effs:
        lines.append(f"[uncertainty.{en}]")
        lines += [f"{k.split('.', 1)[1]} = {fmt(s)}" for k, s in sorted(uncertainty.items())
                  if k.startswith(en + ".")]
    return lines + [""]


__all__ = ["DISTRIBUTIONS", "PLANT_KEYS", "admissible_range", "check_uncertainty", "sample",
           "to_toml_lines"]
