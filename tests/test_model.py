"""Symbolic model: si, the quasi-linear form reproduces the nonlinear model."""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from tests.conftest import random_params
from workbench.model.symbolic import output, plant_rhs, quasi_linear, rhs, si, symbols


def test_si_value_and_derivatives_exact_at_zero():
    a = ca.SX.sym("a")
    f = ca.Function("d", [a], [si()(a), ca.jacobian(si()(a), a), ca.hessian(si()(a), a)[0]])
    v, d1, d2 = (float(x) for x in f(0.0))
    assert v == 1.0 and d1 == 0.0
    np.testing.assert_allclose(d2, -1 / 3, rtol=1e-14)
    for x in [1e-300, 1e-8, 0.05, 0.0999999, 0.1, 0.10000001, 1.0, -2.5, 3.0]:
        v, d1, _ = (float(y) for y in f(x))
        np.testing.assert_allclose(v, math.sin(x) / x, rtol=2e-16)
        want = (x * math.cos(x) - math.sin(x)) / x ** 2 if abs(x) > 1e-3 else -x / 3
        np.testing.assert_allclose(d1, want, rtol=1e-9, atol=1e-300)


def test_quasi_linear_reproduces_nonlinear_rhs(rng):
    ql, f, y = quasi_linear(), rhs(), output()
    for k in range(20):
        prm = random_params(rng)
        p = prm.vector()
        alphas = np.concatenate([[0.0, 1e-12, -1e-7, math.pi / 2 - 1e-9, -(math.pi / 2 - 1e-6)],
                                 rng.uniform(-math.pi / 2, math.pi / 2, 25)])
        for al in alphas:
            X = np.array([al, *rng.normal(size=3)])
            u, tau = rng.normal(), rng.normal()
            A, b, e, c = (np.array(z, dtype=float) for z in ql(al, p))
            xdot_ql = A @ X + b.ravel() * u + e.ravel() * tau
            xdot_nl = np.array(f(X, u, tau, p)).ravel()
            np.testing.assert_allclose(xdot_ql, xdot_nl, rtol=1e-13, atol=1e-13 * np.abs(xdot_nl).max())
            np.testing.assert_allclose(c.ravel() @ X, float(y(X, p)), rtol=1e-13, atol=1e-15)


def test_plant_rhs_adds_the_friction_torque(params):
    f = plant_rhs(params.effects)
    from workbench.model.symbolic import effect_vector

    th = effect_vector(params)
    X = np.array([0.2, 1.5, 0.1, -0.3])
    p = params.vector()
    m, a = params.plant["m"], params.plant["a"]
    b = params.effects["joint_viscous"]["b"]
    mr, eps = params.effects["joint_coulomb"]["m_R0"], params.effects["joint_coulomb"]["epsilon"]
    tau = b * 1.5 + mr * math.tanh(1.5 / eps)
    want = np.array(rhs()(X, 0.4, -tau / (m * a ** 2), p)).ravel()
    np.testing.assert_allclose(np.array(f(X, 0.4, p, th)).ravel(), want, rtol=1e-15)


def test_symbols_declared_once():
    assert symbols() is symbols()
    assert rhs() is rhs()


def test_plant_rhs_refuses_effects_it_cannot_apply(params):
    from workbench.errors import ParameterError

    p = params.copy()
    p.set_effect("input_delay")
    with pytest.raises(ParameterError, match="'input_delay' enters at"):
        plant_rhs(p.effects)


def test_the_test_run_compiles_into_a_temporary_cache():
    # conftest points WORKBENCH_CACHE at a fresh temporary folder: never the user's ~/.cache
    import tempfile

    from workbench.model.compile import cache_root

    root = cache_root().resolve()
    assert root.is_relative_to(Path(tempfile.gettempdir()).resolve())
    assert root.name.startswith("workbench-test-cache-")


def test_compile_cache_prunes_the_least_recently_used(tmp_path):
    import os

    from workbench.model.compile import prune_cache

    for i in range(6):
        f = tmp_path / f"f{i}.so"
        f.write_bytes(b"x")
        os.utime(f, (1000 + i, 1000 + i))
    (tmp_path / "notes.txt").write_text("kept")
    assert prune_cache(tmp_path, max_files=6, keep=3) == 0
    os.utime(tmp_path / "f0.so", (2000, 2000))     # used recently: kept
    (tmp_path / "f6.so").write_bytes(b"x")
    assert prune_cache(tmp_path, max_files=6, keep=3) == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f0.so", "f5.so", "f6.so",
                                                           "notes.txt"]
