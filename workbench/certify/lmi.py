"""The semidefinite programs of the certificates (cvxpy, solver Clarabel).

:class:`LyapunovLMI` maximises the margin t subject to I <= P <= kappa I (a
normalisation: the inequality is homogeneous in P), the remainder LMIs
-(W_k^T P + P W_k) <= tau_k I and V_j^T P + P V_j + g P + (R_j . tau) I <= -t I at
the sample matrices V_j of :func:`workbench.certify.family.discretise` (scaled by a
power-of-two diagonal and normalised to max ||V_j|| = 1, g = 2 gamma / ||V||). t > 0
gives a candidate; the candidate becomes a certificate only when the solver-free check
of :mod:`workbench.certify.check` passes.

:class:`NonexistenceLMI` is the theorem of the alternative: Z_j >= 0,
sum tr Z_j = 1 and sum_j (V_j Z_j + Z_j V_j^T + g Z_j) >= s I with s > 0 proves that
no P >= 0, P != 0 satisfies V_j^T P + P V_j + g P <= 0 at those samples: taking the
inner product with P gives 0 < s tr P <= sum_j <V_j^T P + P V_j + g P, Z_j> <= 0.

Both problems are built once per shape with :class:`cvxpy.Parameter` data (DPP: every
product is parameter times variable) and re-solved; :func:`solve_lmi_naive` rebuilds
the same problem from constants (the benchmark's baseline). They are the programs of the
kinds :class:`~workbench.certify.lmi_kinds.CommonLyapunov` and
:class:`~workbench.certify.lmi_kinds.Nonexistence`, which import this module (the only
one that imports cvxpy) only when they solve.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import lru_cache

import cvxpy as cp
import numpy as np

from workbench.certify.family import Discretisation, scale_matrices
from workbench.errors import SolverError


@dataclass
class LMISolution:
    """Outcome of one solve of :class:`LyapunovLMI` (scaled coordinates).

    Attributes
    ----------
    P : numpy.ndarray or None, shape (n, n)
        P in the scaled coordinates z = D^-1 x.
    t : float or None
        Optimal margin of the normalised problem (> 0: candidate certificate).
    status : str
        cvxpy status (``"optimal"``, ``"optimal_inaccurate"``, ...) or ``"solver_error"``.
    message : str
    """

    P: np.ndarray | None
    t: float | None
    status: str
    message: str = ""


def _normalise(disc: Discretisation, d: np.ndarray, gamma: float):
    V = scale_matrices(disc.V, d)
    W = scale_matrices(disc.W, d)
    c = 1.0 / max(np.max(np.linalg.norm(V, 2, axis=(1, 2))), 1e-300)
    return V * c, W * c, disc.R, 2.0 * gamma * c


class LyapunovLMI:
    """max t s.t. I <= P <= kappa I, -(W_k^T P + P W_k) <= tau_k I, tau >= 0,
    V_j^T P + P V_j + g P + (R_j . tau) I <= -t I  (j = 1..m).

    Built once for a shape (n, m, K) with the data as :class:`cvxpy.Parameter`
    (DPP: each product has one parameter and one variable), then re-solved.

    Parameters
    ----------
    n, m, K : int
        State dimension, number of sample matrices, number of monomials.
    """

    def __init__(self, n: int, m: int, K: int):
        self.shape = (n, m, K)
        I = np.eye(n)
        self.V = [cp.Parameter((n, n), name=f"V{j}") for j in range(m)]
        self.W = [cp.Parameter((n, n), name=f"W{k}") for k in range(K)]
        self.R = cp.Parameter((m, K), nonneg=True, name="R") if K else None
        self.g = cp.Parameter(nonneg=True, name="g")
        self.kappa = cp.Parameter(pos=True, name="kappa")
        self.P = cp.Variable((n, n), symmetric=True, name="P")
        self.t = cp.Variable(name="t")
        cons = [self.P >> I, self.P << self.kappa * I]
        if K:
            self.tau = cp.Variable(K, nonneg=True, name="tau")
            cons += [-(W.T @ self.P + self.P @ W) << self.tau[k] * I
                     for k, W in enumerate(self.W)]
        for j, V in enumerate(self.V):
            lhs = V.T @ self.P + self.P @ V + self.g * self.P
            if K:
                lhs = lhs + (self.R[j] @ self.tau) * I
            cons.append(lhs << -self.t * I)
        self.problem = cp.Problem(cp.Maximize(self.t), cons)

    def solve(self, V, W, R, g, kappa: float) -> LMISolution:
        """Set the data (normalised, scaled) and the bound on cond(P); solve with Clarabel."""
        for par, val in zip(self.V, V):
            par.value = val
        for par, val in zip(self.W, W):
            par.value = val
        if self.R is not None:
            self.R.value = np.asarray(R)
        self.g.value = float(g)
        self.kappa.value = float(kappa)
        return _run(self.problem, self.P, self.t)


def _run(problem: cp.Problem, P, t) -> LMISolution:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the status says it; we check P ourselves
            # warm_start=False: cvxpy would re-use Clarabel's solver object, and results
            # then depend (~1e-5 relative) on what the process solved before
            problem.solve(solver=cp.CLARABEL, warm_start=False)
    except cp.error.SolverError as exc:
        return LMISolution(None, None, "solver_error", str(exc).splitlines()[0] if str(exc) else "")
    status = str(problem.status)
    if P.value is None or t.value is None:
        return LMISolution(None, None, status, "the solver returned no point")
    Pv = np.asarray(P.value, dtype=float)
    return LMISolution((Pv + Pv.T) / 2.0, float(t.value), status)


def solve_lmi_naive(V: np.ndarray, W: np.ndarray, R: np.ndarray, g: float,
                    kappa: float) -> LMISolution:
    """The same problem as :class:`LyapunovLMI`, rebuilt from constants (benchmark baseline)."""
    V, W, R = np.asarray(V), np.asarray(W), np.asarray(R)
    n = V.shape[1]
    K = W.shape[0]
    I = np.eye(n)
    P = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    cons = [P >> I, P << kappa * I]
    if K:
        tau = cp.Variable(K, nonneg=True)
        cons += [-(W[k].T @ P + P @ W[k]) << tau[k] * I for k in range(K)]
    for j in range(V.shape[0]):
        lhs = V[j].T @ P + P @ V[j] + g * P
        if K:
            lhs = lhs + (R[j] @ tau) * I
        cons.append(lhs << -t * I)
    return _run(cp.Problem(cp.Maximize(t), cons), P, t)


class NonexistenceLMI:
    """max s s.t. Z_j >= 0, sum_j tr Z_j = 1, sum_j (V_j Z_j + Z_j V_j^T + g Z_j) >= s I.

    s > 0 proves that no P >= 0, P != 0 has V_j^T P + P V_j + g P <= 0 for all j
    (take the inner product with P), so in particular no strict common Lyapunov
    function. The test is conservative where only a singular P >= 0 satisfies the
    non-strict inequality (then s = 0 and nothing is proven). Built once per shape,
    re-solved.
    """

    def __init__(self, n: int, m: int):
        self.shape = (n, m)
        I = np.eye(n)
        self.V = [cp.Parameter((n, n), name=f"V{j}") for j in range(m)]
        self.g = cp.Parameter(nonneg=True, name="g")
        self.Z = [cp.Variable((n, n), PSD=True, name=f"Z{j}") for j in range(m)]
        self.s = cp.Variable(name="s")
        total = sum(V @ Z + Z @ V.T + self.g * Z for V, Z in zip(self.V, self.Z))
        cons = [sum(cp.trace(Z) for Z in self.Z) == 1, total >> self.s * I]
        self.problem = cp.Problem(cp.Maximize(self.s), cons)

    def solve(self, V, g) -> tuple[np.ndarray | None, float | None, str]:
        """Return (Z of shape (m, n, n), s, status)."""
        for par, val in zip(self.V, V):
            par.value = val
        self.g.value = float(g)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.problem.solve(solver=cp.CLARABEL, warm_start=False)
        except cp.error.SolverError:
            return None, None, "solver_error"
        if self.s.value is None:
            return None, None, str(self.problem.status)
        Z = np.array([np.asarray(z.value, dtype=float) for z in self.Z])
        return Z, float(self.s.value), str(self.problem.status)


@lru_cache(maxsize=32)
def lyapunov_problem(n: int, m: int, K: int) -> LyapunovLMI:
    """The cached :class:`LyapunovLMI` of a shape (built once per process)."""
    return LyapunovLMI(n, m, K)


@lru_cache(maxsize=32)
def nonexistence_problem(n: int, m: int) -> NonexistenceLMI:
    """The cached :class:`NonexistenceLMI` of a shape."""
    return NonexistenceLMI(n, m)


def normalised_data(disc: Discretisation, d: np.ndarray,
                    gamma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(V, W, R, g) of the SDP in scaled coordinates, normalised to max ||V_j|| = 1."""
    return _normalise(disc, d, gamma)


def solver_record() -> dict[str, str]:
    """The solver and the interface that solve these programs (a certificate's
    ``solver.name`` and ``solver.interface``).

    Returns
    -------
    dict
        ``{"name": "CLARABEL", "interface": "cvxpy <version>"}``.
    """
    return {"name": "CLARABEL", "interface": f"cvxpy {cp.__version__}"}


def check_solution_finite(sol: LMISolution) -> None:
    """Raise :class:`SolverError` when a solver point contains NaN or inf."""
    if sol.P is not None and not np.all(np.isfinite(sol.P)):
        raise SolverError(f"the solver returned a non-finite P (status {sol.status})")


__all__ = ["LMISolution", "LyapunovLMI", "NonexistenceLMI", "check_solution_finite",
           "lyapunov_problem", "nonexistence_problem", "normalised_data", "solve_lmi_naive",
           "solver_record"]
