"""Derived design: poles, independent cross-checks, raw vs compact form, domain errors."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from tests.conftest import random_params
from workbench.design import ALPHA_LIMIT, evaluate, formula, functions, gains
from workbench.design.derive import ANGLE_FUNCTIONS, AngleFunctions, DesignFunctions, raw_functions
from workbench.errors import DomainError, InputTypeError, OptionError
from workbench.model.symbolic import quasi_linear


def _coeff_rel_error(M, root):
    have = np.poly(M)
    want = np.poly(np.full(M.shape[0], root))
    return np.max(np.abs(have - want) / np.abs(want))


def test_poles_at_s_R_and_s_O_random_angles_and_params(rng):
    for _ in range(15):
        prm = random_params(rng)
        al = rng.uniform(-ALPHA_LIMIT + 1e-3, ALPHA_LIMIT - 1e-3, 20)
        al[0] = 0.0
        A_R = evaluate("A_R", al, prm)
        A_Ocl = evaluate("A_Ocl", al, prm)
        for j in range(al.size):
            assert _coeff_rel_error(A_R[j], prm.design["s_R"]) < 1e-6
            assert _coeff_rel_error(A_Ocl[j], prm.design["s_O"]) < 1e-6
            # the eigenvalues themselves, within the round-off of a multiple root
            lam = np.linalg.eigvals(A_R[j])
            floor = (np.finfo(float).eps * np.linalg.norm(A_R[j], 2)) ** 0.25
            assert np.max(np.abs(lam - prm.design["s_R"])) < 20 * floor


def test_k_R_matches_python_control_acker(rng):
    ql = quasi_linear()
    for _ in range(10):
        prm = random_params(rng)
        al = float(rng.uniform(-1.5, 1.5))
        A, b, _e, _c = (np.array(z, dtype=float) for z in ql(al, prm.vector()))
        k_ref = np.asarray(ct.acker(A, b, [prm.design["s_R"]] * 4)).ravel()
        np.testing.assert_allclose(gains(al, prm).k_R[0], k_ref, rtol=1e-7)


def test_compact_equals_raw_derivation(rng):
    raw, comp = raw_functions(), functions()
    for _ in range(5):
        p = random_params(rng).vector()
        for al in [0.0, 1e-9, 0.07, 0.1, -0.6, 1.4]:
            for name in ANGLE_FUNCTIONS:
                r = np.array(raw[name](al, p), dtype=float)
                c = np.array(comp[name](al, p), dtype=float)
                np.testing.assert_allclose(c, r, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(r).max()),
                                           err_msg=f"{name} at alpha = {al}")


def test_design_functions_are_typed_and_named():
    f, raw = functions(), raw_functions()
    assert isinstance(f, DesignFunctions) and type(raw) is AngleFunctions
    assert AngleFunctions.names() == ANGLE_FUNCTIONS
    assert DesignFunctions.names() == ANGLE_FUNCTIONS + ("gains", "energy", "E_up",
                                                         "energy_rate", "swingup")
    for name in DesignFunctions.names():       # each attribute is the function of its name
        assert f[name] is getattr(f, name) and getattr(f, name).name() == name
    with pytest.raises(OptionError, match="unknown derived function 'gains'"):
        raw["gains"]
    with pytest.raises(OptionError, match="unknown derived function 'k_r'; expected one of"):
        f["k_r"]


def test_gains_finite_and_smooth_at_zero(params):
    g = gains([-1e-9, 0.0, 1e-9], params)
    for arr in (g.k_R, g.k_V, g.k_S, g.H_O):
        assert np.all(np.isfinite(arr))
        np.testing.assert_allclose(arr[0], arr[1], rtol=1e-12)
        np.testing.assert_allclose(arr[2], arr[1], rtol=1e-12)


def test_known_closed_forms_at_zero(params):
    # alpha = 0: si = cos = 1 (a hand check of the derived k_R3 and h51)
    g = gains(0.0, params)
    a, T1, gg = params.plant["a"], params.plant["T1"], params.plant["g"]
    s_R, s_O = params.design["s_R"], params.design["s_O"]
    np.testing.assert_allclose(g.k_R[0, 2], -T1 * a * s_R ** 4 / gg, rtol=1e-14)
    np.testing.assert_allclose(g.H_O[0, 4, 0], -s_O ** 3, rtol=1e-14)


def test_grid_evaluation_matches_pointwise(params, rng):
    al = rng.uniform(-1.5, 1.5, 5000)
    g = gains(al, params)
    f = functions().gains
    for j in [0, 1, 4095, 4096, 4999]:
        k_R, k_V, k_S, H_O = (np.array(z, dtype=float) for z in f(al[j], params.vector()))
        np.testing.assert_allclose(g.k_R[j], k_R.ravel(), rtol=1e-14)
        np.testing.assert_allclose(g.k_V[j], k_V.ravel(), rtol=1e-14)
        np.testing.assert_allclose(g.k_S[j], k_S.ravel(), rtol=1e-14)
        np.testing.assert_allclose(g.H_O[j], H_O, rtol=1e-14)


def test_vm_path_matches_jit(params, monkeypatch, rng):
    from workbench.model.grid import GridEvaluator

    al = rng.uniform(-1.5, 1.5, 100)
    vm = GridEvaluator(functions().gains, jit=False)(al, params.vector())
    np.testing.assert_allclose(vm[0][:, :, 0], gains(al, params).k_R, rtol=1e-13)


@pytest.mark.parametrize("bad", [math.pi / 2, -math.pi / 2, 1.6, 3.0, float("nan"), float("inf")])
def test_out_of_domain_gives_clear_error(bad, params):
    with pytest.raises(DomainError, match=r"alpha = .*(outside the design domain|not finite)"):
        gains(bad, params)


def test_singularity_message_names_the_factor(params):
    with pytest.raises(DomainError, match=r"cos\(alpha\) = 0"):
        gains([0.0, math.pi / 2], params)


def test_bad_types_and_names(params):
    with pytest.raises(InputTypeError, match="alpha must be a number"):
        gains("zero", params)
    with pytest.raises(InputTypeError, match="params must be a workbench Parameters"):
        gains(0.0, {"a": 1})
    with pytest.raises(OptionError, match="unknown derived function 'k_X'"):
        evaluate("k_X", 0.0, params)


def test_formulas_are_readable():
    s = str(formula("k_R", (3, 0)))
    assert "si(alpha)" in s and "s_R" in s
    assert str(formula("H_O", (0, 0))) == "-3*s_O"


def test_swingup_law_never_increases_energy_error(params, rng):
    f = functions()
    p = params.vector()
    v_max = params.plant["v_max"]
    for _ in range(300):
        X = np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-10, 10), 0.0, rng.normal()])
        v, _u, _vu = (float(z) for z in f.swingup(X, p, v_max))
        _E, E_tilde = (float(z) for z in f.energy(X, p))
        E_dot = float(f.energy_rate(X, v, 0.0, p)[0])
        assert E_tilde * E_dot <= 1e-12 * abs(E_tilde) * (1 + abs(E_dot))
        assert abs(v) <= v_max
