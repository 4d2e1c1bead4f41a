"""Typed parameter set of the rig, its TOML format, validation and provenance.

One format serves every command::

    [plant]                 # physical rig: g, a, m, T1, rail_length, u_max, v_max
    [design]                # s_R, s_O, swing-up gain and band, sample time, ...
    [sim]                   # measurement noise and quantisation of the simulated rig
    [effects.<name>]        # the physical effects in the model, e.g. the friction (2):
                            # [effects.joint_viscous] b, [effects.joint_coulomb] m_R0, epsilon

Keys a file leaves out take the defaults, except that a file which has an
``[effects]`` table (or any ``[effects.*]`` table) defines the model's effects
completely: no default effect is added behind the user's back. An empty ``[effects]``
table means a model without effects; a file without any ``[effects]`` table takes the
default friction (``joint_viscous``, ``joint_coulomb``). :meth:`Parameters.to_toml`
always writes the ``[effects]`` table, so every written set reloads as itself. Every default value, its unit and the reason it was
chosen live in :data:`FIELDS` below (the paper gives no numbers).
"""

from __future__ import annotations

import hashlib
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from workbench.errors import InputTypeError, OutputExistsError, ParameterError
from workbench.files import atomic_write_bytes, atomic_write_text  # noqa: F401  (old home)
from workbench.model.effects import (  # noqa: F401  (EffectParamSpec: old home)
    DEFAULT_LIBRARY, EffectLibrary, EffectParamSpec,
)
from workbench.model.ranges import PLAUSIBLE
from workbench.model.uncertainty import check_uncertainty, to_toml_lines
from workbench.validate import MAX_TOML_BYTES, check_toml_text

# Order of the numeric parameter vector ``p`` that every CasADi function takes.
PARAM_NAMES: tuple[str, ...] = ("g", "a", "m", "T1", "s_R", "s_O", "k_E")


@dataclass(frozen=True)
class FieldSpec:
    """Schema of one scalar parameter.

    Attributes
    ----------
    section, key : str
        TOML table and key.
    default : float
        Built-in default value.
    unit : str
        SI unit of the value.
    check : str
        One of ``"positive"``, ``"negative"``, ``"nonnegative"``, ``"any"``.
    meaning : str
        One line: what the value is.
    rationale : str
        Why the default was chosen (the paper gives no numbers).
    """

    section: str
    key: str
    default: float
    unit: str
    check: str
    meaning: str
    rationale: str


FIELDS: tuple[FieldSpec, ...] = (
    # --- plant -----------------------------------------------------------------
    FieldSpec("plant", "g", 9.81, "m/s^2", "positive", "gravitational acceleration",
              "standard gravity rounded as in most laboratory models"),
    FieldSpec("plant", "a", 0.5, "m", "positive", "rod length (pivot to end mass)",
              "typical laboratory pendulum of 0.3-0.6 m; the open-loop unstable pole is "
              "sqrt(g/a)"),
    FieldSpec("plant", "m", 0.25, "kg", "positive", "end mass at the tip of the massless rod",
              "a 250 g brass or steel tip mass, common on belt-driven rigs"),
    FieldSpec("plant", "T1", 0.05, "s", "positive",
              "time constant of the underlying carriage velocity loop (3)",
              "a DC servo with toothed belt and a PI velocity loop closes at about "
              "20 rad/s (T1 = 1/20 s)"),
    FieldSpec("plant", "rail_length", 1.2, "m", "positive",
              "usable rail length of the carriage (the carriage must stay within "
              "+-rail_length/2 of the centre)",
              "short desktop rail of 1.2 m, as on most commercial pendulum rigs"),
    FieldSpec("plant", "u_max", 2.0, "m/s", "positive",
              "limit of the commanded carriage velocity |u|",
              "belt drives of this size reach about 2 m/s"),
    FieldSpec("plant", "v_max", 15.0, "m/s^2", "positive",
              "limit of the carriage acceleration used by the swing-up",
              "about 1.5 g, below the slip limit of a toothed belt with a light carriage"),
    # --- design ----------------------------------------------------------------
    FieldSpec("design", "s_R", -6.0, "rad/s", "negative",
              "fourfold closed-loop eigenvalue of the state feedback (14)",
              "somewhat faster than the open-loop unstable pole sqrt(g/a), slow enough "
              "to keep the carriage on a short rail"),
    FieldSpec("design", "s_O", -30.0, "rad/s", "negative",
              "fivefold eigenvalue of the state and disturbance observer (28)",
              "five times faster than s_R, the usual separation rule of thumb"),
    FieldSpec("design", "k_E", 2.0, "1/s", "positive",
              "gain of the energy-based swing-up law (44), normalised: "
              "v = -k_E (E_tilde/E_up) (dE/dt)/(dv m), saturated at v_max",
              "pumps the energy of a 0.5 m pendulum up in a few swings"),
    FieldSpec("design", "swingup_band", 0.35, "rad", "positive",
              "band |alpha| < swingup_band in which the swing-up hands over to the "
              "tracking controller",
              "about 20 degrees: inside it the gain k(alpha) is moderate"),
    FieldSpec("design", "sample_time", 1e-3, "s", "positive",
              "sample time of the digital controller and observer (zero-order hold)",
              "1 kHz, as usual for such rigs"),
    FieldSpec("design", "derivative_filter", 0.01, "s", "positive",
              "time constant of the low-pass-filtered differentiation of the "
              "disturbance estimate for (37)",
              "a tenth of the disturbance's dominant time scale, above the sample time"),
    # swing-up on a finite rail (workbench.design.swingup)
    FieldSpec("design", "swingup_energy_tol", 0.1, "-", "positive",
              "hand-over needs |E - E_up| < swingup_energy_tol * E_up as well as the band",
              "10 %: inside the band the pendulum then moves slowly enough to be caught"),
    FieldSpec("design", "swingup_energy_margin", 0.1, "-", "nonnegative",
              "the energy law aims at E_up (1 + margin) to overcome the joint friction",
              "without it the default friction leaves a 7 % energy deficit and the pendulum "
              "turns back 0.4 rad short of upright, outside the band"),
    FieldSpec("design", "rail_omega", 0.8, "rad/s", "positive",
              "natural frequency of the rail-keeping term -w^2 x - 2 z w x_dot of the swing-up",
              "well below the swing frequency sqrt(g/a), so the pumping keeps most of its "
              "rate (the fraction is design.swingup.pumping_factor)"),
    FieldSpec("design", "rail_zeta", 1.0, "-", "positive",
              "damping ratio of the rail-keeping term of the swing-up",
              "critically damped: the carriage returns without overshoot"),
    FieldSpec("design", "kick_accel", 3.0, "m/s^2", "nonnegative",
              "amplitude of the one-period sine kick that starts the swing-up from rest",
              "at rest the energy law gives v = 0; 3 m/s^2 for 0.3 s moves the carriage "
              "4 cm and sets the pendulum swinging at ~0.6 rad/s"),
    FieldSpec("design", "kick_time", 0.3, "s", "positive",
              "duration of the swing-up kick (one sine period, zero net velocity)",
              "short against the swing period 1.4 s"),
    # --- simulated measurements -----------------------------------------------
    FieldSpec("sim", "noise_std_x", 1e-6, "m", "nonnegative",
              "standard deviation of white measurement noise on x",
              "the paper's value (Sect. 6)"),
    FieldSpec("sim", "noise_std_alpha", 1e-6, "rad", "nonnegative",
              "standard deviation of white measurement noise on alpha",
              "the paper's value (Sect. 6)"),
    FieldSpec("sim", "quant_x", 0.0, "m", "nonnegative",
              "quantisation step of the position measurement (0: off)",
              "off by default, as in the paper"),
    FieldSpec("sim", "quant_alpha", 0.0, "rad", "nonnegative",
              "quantisation step of the angle encoder (0: off)",
              "off by default, as in the paper; a 10,000-line encoder has 1.57e-4 rad"),
)

# PLAUSIBLE (the plausible range of every scalar) lives in workbench.model.ranges, which
# the [uncertainty] table's checks share

SECTIONS: tuple[str, ...] = ("plant", "design", "sim")


def _default_effects(library: EffectLibrary) -> dict[str, dict[str, float]]:
    # the effects that have default values (Effect.default_values), in the library's
    # order: in the default library, the friction (2) of the simulation,
    # b * alpha_dot + m_R0 * tanh(alpha_dot / eps)
    return {e.name: dict(e.default_values) for e in library.effects()
            if e.default_values is not None}


@dataclass
class Parameters:
    """The parameter set in force.

    Attributes
    ----------
    plant, design, sim : dict of str to float
        Scalar parameters by section (see :data:`FIELDS` for units).
    effects : dict of str to dict of str to float
        Physical effects in the model and their parameters.
    source : dict of str to str
        Where each value comes from, keyed ``"section.key"`` or
        ``"effects.<name>.<key>"``: ``"default"`` or ``"file <path>"``.
    path : str or None
        The file the set was loaded from.
    uncertainty : dict
        The validated ``[uncertainty]`` table of the truth plant
        (:mod:`workbench.model.uncertainty`), empty when the file has none.
    library : EffectLibrary
        Where the effects are looked up (default
        :data:`~workbench.model.effects.DEFAULT_LIBRARY`); copies keep it.
    """

    plant: dict[str, float]
    design: dict[str, float]
    sim: dict[str, float]
    effects: dict[str, dict[str, float]]
    source: dict[str, str] = field(default_factory=dict)
    path: str | None = None
    uncertainty: dict[str, dict[str, Any]] = field(default_factory=dict)
    library: EffectLibrary = field(default=DEFAULT_LIBRARY, compare=False, repr=False)

    # -- construction ---------------------------------------------------------
    @classmethod
    def default(cls, library: EffectLibrary = DEFAULT_LIBRARY) -> "Parameters":
        """The built-in default set, every value marked ``"default"``.

        Parameters
        ----------
        library : EffectLibrary
            The set's effect library; its effects with ``default_values`` are the set's
            effects.
        """
        secs: dict[str, dict[str, float]] = {s: {} for s in SECTIONS}
        source = {}
        for f in FIELDS:
            secs[f.section][f.key] = float(f.default)
            source[f"{f.section}.{f.key}"] = "default"
        eff = _default_effects(library)
        for name, vals in eff.items():
            for k in vals:
                source[f"effects.{name}.{k}"] = "default"
        out = cls(plant=secs["plant"], design=secs["design"], sim=secs["sim"],
                  effects=eff, source=source, library=library)
        out.validate()
        return out

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], origin: str = "mapping",
                     library: EffectLibrary = DEFAULT_LIBRARY) -> "Parameters":
        """Build and validate a set from a nested mapping (as read from TOML).

        Parameters
        ----------
        data : mapping
            ``{"plant": {...}, "design": {...}, "sim": {...}, "effects": {...}}``;
            missing sections or keys take the defaults, except the effects (see module
            docstring).
        origin : str
            Text recorded as the source of every given value.
        library : EffectLibrary
            Where the ``[effects]`` tables' effects are looked up.

        Raises
        ------
        ParameterError
            Unknown section or key, wrong type, or a value outside its range.
        """
        if not isinstance(data, Mapping):
            raise InputTypeError(f"parameter data must be a mapping, got {type(data).__name__}")
        out = cls.default(library)
        known = set(SECTIONS) | {"effects", "uncertainty"}
        for sec in data:
            if sec not in known:
                raise ParameterError(
                    f"unknown section [{sec}] in {origin}; expected one of "
                    f"{sorted(known)}")
        spec = {(f.section, f.key): f for f in FIELDS}
        for sec in SECTIONS:
            table = data.get(sec, {})
            if not isinstance(table, Mapping):
                raise ParameterError(f"[{sec}] in {origin} must be a table, got {table!r}")
            for key, val in table.items():
                if (sec, key) not in spec:
                    raise ParameterError(
                        f"unknown key {sec}.{key} = {val!r} in {origin}; known keys of "
                        f"[{sec}]: {sorted(k for s, k in spec if s == sec)}")
                getattr(out, sec)[key] = _as_float(f"{sec}.{key}", val)
                out.source[f"{sec}.{key}"] = origin
        if "effects" in data:
            effects = data["effects"]
            if not isinstance(effects, Mapping):
                raise ParameterError(f"[effects] in {origin} must hold tables, got {effects!r}")
            out.effects = {}
            for k in [k for k in out.source if k.startswith("effects.")]:
                del out.source[k]
            for name, table in effects.items():
                out.set_effect(name, table, origin=origin)
        out.validate()
        if "uncertainty" in data:
            out.uncertainty = check_uncertainty(data["uncertainty"], out, origin)
        return out

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Parameters":
        """Read and validate a TOML parameter file.

        Raises
        ------
        ParameterError
            The file is missing, is not valid TOML, or fails validation.
        """
        p = Path(path)
        if p.is_dir():
            raise ParameterError(f"parameter file {str(p)!r} is a folder; expected a TOML file")
        if not p.is_file():
            raise ParameterError(f"parameter file {str(p)!r} does not exist")
        size = p.stat().st_size
        if size > MAX_TOML_BYTES:     # refused before it is read
            raise ParameterError(f"parameter file {str(p)!r} has {size} bytes, more than the "
                                 f"{MAX_TOML_BYTES} bytes a TOML parameter file may have")
        try:
            text = p.read_bytes().decode("utf-8-sig")
            # size, nesting and dotted keys first: tomllib's cost grows faster than the text
            check_toml_text(text, f"parameter file {str(p)!r}", ParameterError)
            data = tomllib.loads(text)
        except UnicodeDecodeError as exc:
            raise ParameterError(f"parameter file {str(p)!r} is not UTF-8 text (byte "
                                 f"{exc.object[exc.start]:#04x} at offset {exc.start}); expected "
                                 f"a TOML file") from None
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError(f"parameter file {str(p)!r} is not valid TOML: {exc}") from None
        out = cls.from_mapping(data, origin=f"file {p}")
        out.path = str(p)
        return out

    # -- effects ----------------------------------------------------------------
    def set_effect(self, name: str, values: Mapping[str, Any] | None = None,
                   origin: str = "user") -> None:
        """Add (or replace) a physical effect with its parameters.

        Missing parameters of the effect take the effect's defaults.

        Raises
        ------
        ParameterError
            Unknown effect, unknown parameter, bad type or value out of bounds.
        """
        eff = self.library.get(name)
        values = {} if values is None else values
        if not isinstance(values, Mapping):
            raise ParameterError(f"[effects.{name}] must be a table, got {values!r}")
        known = {ps.name: ps for ps in eff.params}
        for key in values:
            if key not in known:
                raise ParameterError(
                    f"unknown key effects.{name}.{key} = {values[key]!r}; "
                    f"{name} has parameters {sorted(known)}")
        table = {}
        for ps in eff.params:
            if ps.name in values:
                table[ps.name] = _as_float(f"effects.{name}.{ps.name}", values[ps.name])
                self.source[f"effects.{name}.{ps.name}"] = origin
            else:
                table[ps.name] = float(ps.default)
                self.source[f"effects.{name}.{ps.name}"] = "default"
        self.effects[name] = table
        self._check_effect(name)

    def without_effect(self, name: str) -> "Parameters":
        """A copy without effect ``name`` (no error if it is absent)."""
        out = self.copy()
        out.effects.pop(name, None)
        for k in [k for k in out.source if k.startswith(f"effects.{name}.")]:
            del out.source[k]
        return out

    # -- validation -------------------------------------------------------------
    def validate(self) -> None:
        """Check every value against its schema.

        Raises
        ------
        ParameterError
            Naming the key and the value received and what was expected.
        """
        for f in FIELDS:
            val = getattr(self, f.section).get(f.key)
            name = f"{f.section}.{f.key}"
            if val is None:
                raise ParameterError(f"{name} is missing")
            if not math.isfinite(val):
                raise ParameterError(f"{name} = {val!r} [{f.unit}] must be finite")
            bad = {"positive": val <= 0, "negative": val >= 0,
                   "nonnegative": val < 0, "any": False}[f.check]
            if bad:
                raise ParameterError(
                    f"{name} = {val!r} [{f.unit}] must be {f.check} ({f.meaning})")
            lo, hi = PLAUSIBLE.get(name, (-1e12, 1e12))
            if not lo <= val <= hi:
                raise ParameterError(
                    f"{name} = {val!r} [{f.unit}] is outside the plausible range "
                    f"[{lo:g}, {hi:g}] {f.unit} ({f.meaning})")
        for name in self.effects:
            self._check_effect(name)
        if self.design["sample_time"] >= self.plant["T1"]:
            raise ParameterError(
                f"design.sample_time = {self.design['sample_time']!r} s must be smaller "
                f"than plant.T1 = {self.plant['T1']!r} s for the digital loop to track (3)")

    def _check_effect(self, name: str) -> None:
        eff = self.library.get(name)
        for ps in eff.params:
            val = self.effects[name].get(ps.name)
            key = f"effects.{name}.{ps.name}"
            if val is None:
                raise ParameterError(f"{key} is missing")
            if not (math.isfinite(val) and ps.lower <= val <= ps.upper):
                raise ParameterError(
                    f"{key} = {val!r} [{ps.unit}] must lie in [{ps.lower}, {ps.upper}] "
                    f"({ps.meaning})")

    # -- access -----------------------------------------------------------------
    def vector(self) -> np.ndarray:
        """The numeric parameter vector ``p`` in the order :data:`PARAM_NAMES`, shape (7,)."""
        d = {**self.plant, **self.design}
        return np.array([d[k] for k in PARAM_NAMES], dtype=float)

    def copy(self) -> "Parameters":
        return Parameters(plant=dict(self.plant), design=dict(self.design), sim=dict(self.sim),
                          effects={k: dict(v) for k, v in self.effects.items()},
                          source=dict(self.source), path=self.path,
                          uncertainty={k: dict(v) for k, v in self.uncertainty.items()},
                          library=self.library)

    def with_library(self, library: EffectLibrary) -> "Parameters":
        """A copy whose effects are looked up in ``library`` (which must have them).

        Raises
        ------
        ParameterError
            An effect of the set that ``library`` does not have.
        """
        if not isinstance(library, EffectLibrary):
            raise InputTypeError(f"library = {library!r}; expected an EffectLibrary")
        out = self.copy()
        out.library = library
        for name in out.effects:
            out._check_effect(name)
        return out

    def replace(self, **changes: float) -> "Parameters":
        """A validated copy with scalar values changed, e.g. ``replace(s_R=-4.0)``.

        Keys are looked up in ``plant``, ``design`` and ``sim``.
        """
        out = self.copy()
        for key, val in changes.items():
            for sec in SECTIONS:
                if key in getattr(out, sec):
                    getattr(out, sec)[key] = _as_float(f"{sec}.{key}", val)
                    out.source[f"{sec}.{key}"] = "user"
                    break
            else:
                raise ParameterError(f"unknown parameter {key!r} = {val!r}; known: "
                                     f"{sorted(f.key for f in FIELDS)}")
        out.validate()
        return out

    def to_mapping(self) -> dict[str, Any]:
        """Nested dict in the TOML layout (sections, then ``effects``)."""
        out: dict[str, Any] = {s: dict(getattr(self, s)) for s in SECTIONS}
        out["effects"] = {k: dict(v) for k, v in self.effects.items()}
        return out

    def digest(self, uncertainty: bool = True) -> str:
        """SHA-256 of the canonical TOML text (identifies the set in reports).

        Parameters
        ----------
        uncertainty : bool
            Include the ``[uncertainty]`` table (default). A stability certificate is
            about the nominal plant, which the table does not change: it uses
            ``digest(uncertainty=False)``, so a rig with the table certifies and checks
            like the same rig without it.
        """
        nominal = self
        if not uncertainty and self.uncertainty:
            nominal = self.copy()
            nominal.uncertainty = {}
        return hashlib.sha256(nominal.to_toml(comments=False).encode()).hexdigest()

    def to_toml(self, comments: bool = True) -> str:
        """The set as TOML text, with units and meanings as comments."""
        lines = []
        if comments:
            lines += ["# Pendulum workbench parameter set (units in the comments).",
                      "# Keys left out of a file take the built-in defaults; a file with an",
                      "# [effects] table (or [effects.*] tables) defines the model's effects",
                      "# completely: an empty [effects] table means no effects, and a file",
                      "# without one takes the default friction.", ""]
        for sec in SECTIONS:
            lines.append(f"[{sec}]")
            for f in FIELDS:
                if f.section != sec:
                    continue
                val = getattr(self, sec)[f.key]
                c = f"  # [{f.unit}] {f.meaning}" if comments else ""
                lines.append(f"{f.key} = {_fmt(val)}{c}")
            lines.append("")
        # always stated: a file without an [effects] table takes the default friction,
        # so a set without effects must say so (an empty [effects] table)
        lines.append("[effects]" + ("  # the model's effects are the [effects.<name>] tables "
                                    "below; none: no effects" if comments else ""))
        lines.append("")
        for name, table in self.effects.items():
            eff = self.library.get(name)
            lines.append(f"[effects.{name}]" + (f"  # {eff.meaning}" if comments else ""))
            for ps in eff.params:
                c = f"  # [{ps.unit}] {ps.meaning}" if comments else ""
                lines.append(f"{ps.name} = {_fmt(table[ps.name])}{c}")
            lines.append("")
        if self.uncertainty:
            lines += to_toml_lines(self.uncertainty)
        return "\n".join(lines)

    def save(self, path: str | os.PathLike, overwrite: bool = False) -> Path:
        """Write the set as TOML, atomically.

        Raises
        ------
        OutputExistsError
            ``path`` exists and ``overwrite`` is false.
        """
        p = Path(path)
        if p.exists() and not overwrite:
            raise OutputExistsError(f"{str(p)!r} exists; refusing to overwrite it")
        atomic_write_text(p, self.to_toml(), exclusive=not overwrite)
        return p

    def table(self) -> list[dict[str, str]]:
        """Rows for a human-readable table: name, value, unit, source, meaning."""
        rows = []
        for f in FIELDS:
            key = f"{f.section}.{f.key}"
            rows.append({"name": key, "value": _fmt(getattr(self, f.section)[f.key]),
                         "unit": f.unit, "source": self.source.get(key, "default"),
                         "meaning": f.meaning,
                         "rationale": f.rationale if self.source.get(key) == "default" else ""})
        for name, table in self.effects.items():
            eff = self.library.get(name)
            for ps in eff.params:
                key = f"effects.{name}.{ps.name}"
                rows.append({"name": key, "value": _fmt(table[ps.name]), "unit": ps.unit,
                             "source": self.source.get(key, "default"), "meaning": ps.meaning,
                             "rationale": eff.default_rationale.get(ps.name, "")
                             if self.source.get(key) == "default" else ""})
        return rows


def _as_float(name: str, val: Any) -> float:
    # bool is an int subclass: a 'true' in a parameter file is a typo, not 1.0
    if isinstance(val, (bool, np.bool_)) or not isinstance(val, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name} = {val!r} has type {type(val).__name__}; expected a number")
    try:
        return float(val)
    except OverflowError:   # an integer beyond the float range (TOML allows 10**400)
        raise ParameterError(f"{name} = {val!r} is too large; expected a number") from None


def _fmt(val: float) -> str:
    return repr(float(val))


def load_params(path: str | os.PathLike | None = None) -> Parameters:
    """The set in ``path``, or the defaults when ``path`` is None."""
    return Parameters.default() if path is None else Parameters.load(path)


__all__ = ["Parameters", "FIELDS", "FieldSpec", "EffectParamSpec", "PARAM_NAMES",
           "SECTIONS", "load_params", "atomic_write_text", "atomic_write_bytes"]

