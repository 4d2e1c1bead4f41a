"""An effect is one class in one file: defined here once, it reaches the ranking, the rig,
the calibration and the margins through an explicit effect library."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from workbench.errors import ParameterError
from workbench.ident.search.ranking import rank_effects
from workbench.ident.fitting.simulate import hidden_case, magnitude_effects
from workbench.studies.truth import detect_effects, magnitude_values, truth_run
from workbench.model.effects import (
    DEFAULT_LIBRARY, Effect, EffectLibrary, EffectMargin, EffectParamSpec,
)
from workbench.model.params import Parameters
from workbench.robust.robustness import MARGIN_SPECS, always_margins, margin_specs

ROOT = Path(__file__).resolve().parents[1]


class JointCubicDamping(Effect):
    """The one definition of the new effect: everything below reads it from here."""

    name = "joint_cubic_damping"
    meaning = "cubic damping in the joint, tau = k3 alpha_dot^3"
    params = (EffectParamSpec("k3", 1e-3, "N m s^3/rad^3", 0.0, 10.0,
                              "cubic damping coefficient"),)
    null = {"k3": 0.0}
    start = {"k3": 0.0}
    excited_in = ("hanging", "freeswing")
    magnitudes = ({"k3": 0.05}, {"k3": 0.02})
    kind_magnitudes = {"freeswing": ({"k3": 2e-3}, {"k3": 5e-4})}
    margin = EffectMargin("k3", 0.0, 5.0, "N m s^3/rad^3", "cubic damping in the joint")

    def joint_torque(self, alpha, alpha_dot, theta):
        return theta["k3"] * alpha_dot ** 3


LIB = DEFAULT_LIBRARY.with_effects(JointCubicDamping())
NAME = JointCubicDamping.name
SHORT = {"rates": (200.0,), "min_s": 3.0, "max_s": 3.0, "max_samples": 600}


def test_the_library_is_immutable_and_the_default_one_unchanged():
    assert NAME in LIB and NAME not in DEFAULT_LIBRARY
    assert LIB.names() == sorted(DEFAULT_LIBRARY.names() + [NAME])
    assert LIB.get(NAME).meaning == JointCubicDamping.meaning
    with pytest.raises(ParameterError, match="unknown effect 'joint_cubic_damping'"):
        DEFAULT_LIBRARY.get(NAME)
    with pytest.raises(ParameterError, match="already in the library"):
        LIB.with_effects(JointCubicDamping())
    with pytest.raises(ParameterError, match="expected an Effect instance"):
        EffectLibrary(["joint_viscous"])
    with pytest.raises(AttributeError, match="immutable"):
        LIB.extra = 1
    # a parameter set of the default library refuses it; one of LIB takes it
    with pytest.raises(ParameterError, match="unknown effect"):
        Parameters.default().set_effect(NAME, {"k3": 0.01})
    prm = Parameters.default(LIB)
    prm.set_effect(NAME, {"k3": 0.01})
    assert prm.copy().library is LIB and "[effects.joint_cubic_damping]" in prm.to_toml()


def test_it_is_ranked():
    meas, model, truth = hidden_case([NAME], 0, duration=3.0, seed=3,
                                     params=Parameters.default(LIB))
    assert truth.effects[NAME] == {"k3": 0.05}
    r = rank_effects(meas, model.with_library(DEFAULT_LIBRARY), library=LIB,
                     candidates=[NAME, "joint_quadratic_drag"], parameters=False, n_jobs=1)
    scored = {c.effect: c for c in r.candidates}
    assert set(scored) == {NAME, "joint_quadratic_drag"}
    assert scored[NAME].score < 0 and np.isfinite(scored[NAME].score)
    assert "k3" in scored[NAME].explanation
    # the model's own library (the default one) does not know it
    with pytest.raises(ParameterError, match="unknown effect 'joint_cubic_damping'"):
        rank_effects(meas, model.with_library(DEFAULT_LIBRARY), candidates=[NAME],
                     parameters=False, n_jobs=1)


def test_the_rig_simulates_it():
    with_it, model, truth, _ = truth_run("hanging", 5, hidden=NAME, library=LIB, **SHORT)
    without, _, truth0, _ = truth_run("hanging", 5, library=LIB, **SHORT)
    assert truth.effects[NAME] == JointCubicDamping.magnitudes[0]
    assert NAME not in model.effects and NAME not in truth0.effects
    np.testing.assert_allclose(with_it.time, without.time)
    assert np.max(np.abs(with_it.alpha - without.alpha)) > 1e-3
    with pytest.raises(ParameterError, match="unknown effect"):
        truth_run("hanging", 5, hidden=NAME, **SHORT)


def test_the_calibration_takes_its_magnitudes_and_kinds_from_the_class():
    spec = importlib.util.spec_from_file_location("ident_calibration",
                                                  ROOT / "analyses" / "ident_calibration.py")
    cal = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cal)
    # the calibration's detection runs are detect_effects' and its magnitudes
    # magnitude_values' (through truth_run); both read the class
    assert cal.DETECT == {k: detect_effects(k) for k in cal.KINDS}
    assert magnitude_values("hanging", NAME, 0, LIB) == {"k3": 0.05}
    assert magnitude_values("hanging", NAME, 1, LIB) == {"k3": 0.02}
    assert magnitude_values("freeswing", NAME, 1, LIB) == {"k3": 5e-4}
    assert NAME in detect_effects("freeswing", LIB) and NAME not in detect_effects(
        "upright_none", LIB)
    assert magnitude_effects(LIB)[-1] == NAME and NAME not in magnitude_effects()
    _, _, truth, _ = truth_run("freeswing", 7, hidden=NAME, magnitude=1, library=LIB,
                               **SHORT)
    assert truth.effects[NAME] == {"k3": 5e-4}


def test_its_margin_comes_from_the_class():
    specs = margin_specs(LIB)
    s = specs[NAME]
    assert (s.name, s.param, s.kind, s.good, s.bad, s.unit) == (
        NAME, "k3", "effect", 0.0, 5.0, "N m s^3/rad^3")
    assert NAME not in MARGIN_SPECS and NAME not in always_margins(LIB)
    # the default library's margins, in the order the robustness report lists them
    assert always_margins() == ("input_delay", "actuator_second_order", "a_ratio_up",
                                "a_ratio_down", "T1_ratio")
    assert [k for k in MARGIN_SPECS if k not in always_margins()] == [
        "joint_coulomb", "velocity_saturation"]
