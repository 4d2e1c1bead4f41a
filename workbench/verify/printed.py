"""The paper's formulas transcribed exactly as printed, for the audit.

These are *not* part of the design: they are a literal copy of what the paper prints
(equation numbers in the keys), so that :mod:`workbench.verify.audit` can check each
against the program's own derivation and against its purpose. Nothing else in the
workbench calls them.

Every function takes a :class:`Context` with NumPy arrays of shape (N,) and returns an
array of shape (N,) (or (N, r, c) for matrices). ``ctx.sn`` is what the paper prints as
``sin(alpha)`` under the reading being checked: ``sin(alpha)`` literally, or
``si(alpha)`` (the reading under which the quasi-linear form (6) makes sense).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Context:
    """Sample points for evaluating printed formulas (all arrays of shape (N,)).

    Attributes
    ----------
    alpha, alpha_dot, x, x_dot, v : states and carriage acceleration [rad, rad/s, m, m/s, m/s^2]
    g, a, m, T1, s_R, s_O, k_tilde : parameters per sample
    sn : what the print calls sin(alpha) under the current reading
    cs : cos(alpha)
    kR : derived k_R1..k_R4, shape (N, 4) (the printed (24), (35), (36) are written in them)
    """

    alpha: np.ndarray
    alpha_dot: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    v: np.ndarray
    g: np.ndarray
    a: np.ndarray
    m: np.ndarray
    T1: np.ndarray
    s_R: np.ndarray
    s_O: np.ndarray
    k_tilde: np.ndarray
    sn: np.ndarray
    cs: np.ndarray
    kR: np.ndarray


def _kR(c: Context):
    return c.kR[:, 0], c.kR[:, 1], c.kR[:, 2], c.kR[:, 3]


def p16_kR1(c: Context) -> np.ndarray:
    return c.T1 * (c.a ** 2 * c.s_R ** 4 + 6 * c.sn * c.g * c.a * c.s_R ** 2 + c.sn ** 2 * c.g ** 2) / (c.g * c.sn * c.cs)


def p16_kR2(c: Context) -> np.ndarray:
    return -4 * c.a * c.T1 * c.s_R * (c.a * c.s_R ** 2 + c.g * c.sn) / (c.g * c.sn * c.cs)


def p16_kR3(c: Context) -> np.ndarray:
    return -(c.s_R ** 4 * c.T1 * c.a) / (c.g * c.sn)


def p16_kR4(c: Context) -> np.ndarray:
    return -(4 * c.s_R ** 3 * c.T1 * c.a + c.g * c.sn) / (c.g * c.sn)


def p24_kV0(c: Context) -> np.ndarray:
    return _kR(c)[2]


def p24_kV1(c: Context) -> np.ndarray:
    return _kR(c)[3] + 1


def p24_kV2(c: Context) -> np.ndarray:
    k1, _k2, k3, _k4 = _kR(c)
    return -(c.sn * c.cs * k3 * c.a - c.g * c.sn * c.T1 + c.cs * k1) / (c.g * c.sn)


def p24_kV3(c: Context) -> np.ndarray:
    _k1, k2, _k3, k4 = _kR(c)
    return -(c.cs * (c.sn * k4 * c.a + c.a * c.sn + k2)) / (c.g * c.sn)


def p29_h11(c: Context) -> np.ndarray:
    return 3 * c.s_O


def p29_h21(c: Context) -> np.ndarray:
    return (3 * c.a * c.s_O ** 2 + c.g * c.sn) / c.a


def p29_h32(c: Context) -> np.ndarray:
    return (2 * c.s_O * c.T1 - 1) / c.T1


def p29_h42(c: Context) -> np.ndarray:
    return (c.T1 ** 2 * c.s_O ** 2 - 2 * c.s_O * c.T1 + 1) / c.T1 ** 2


def p29_h51(c: Context) -> np.ndarray:
    return c.s_O ** 3


def p30_AOcl(c: Context) -> np.ndarray:
    n = c.alpha.size
    M = np.zeros((n, 5, 5))
    M[:, 0, 0] = -3 * c.s_O
    M[:, 0, 1] = 1
    M[:, 1, 0] = -3 * c.s_O ** 2
    M[:, 1, 3] = -c.cs / (c.a * c.T1)
    M[:, 1, 4] = 1
    M[:, 2, 2] = -(2 * c.s_O * c.T1 - 1) / c.T1
    M[:, 2, 3] = 1
    M[:, 3, 2] = -(c.T1 ** 2 * c.s_O ** 2 - 2 * c.s_O * c.T1 + 1) / c.T1 ** 2
    M[:, 3, 3] = -1 / c.T1
    M[:, 4, 0] = -c.s_O ** 3
    return M


def p35_kS0(c: Context) -> np.ndarray:
    k1, _k2, k3, _k4 = _kR(c)
    return -(c.a * (c.sn * c.a * k3 + k1)) / (c.g * c.sn)


def p36_kS1(c: Context) -> np.ndarray:
    _k1, k2, _k3, k4 = _kR(c)
    return -(c.a * (c.sn * c.a * k4 + c.a * c.sn + k2)) / (c.g * c.sn)


def p42_E(c: Context) -> np.ndarray:
    return c.m * c.a ** 2 / 2 * c.alpha_dot ** 2 + c.m * c.g * c.a * np.cos(c.alpha)


def p43_Edot(c: Context) -> np.ndarray:
    return c.m * c.g * c.a * np.cos(c.alpha) * c.alpha_dot * c.v


def p44_v(c: Context) -> np.ndarray:
    E_tilde = p42_E(c) - c.m * c.g * c.a
    return -c.k_tilde * E_tilde * (c.m * c.g * c.a * np.cos(c.alpha) * c.alpha_dot) ** 2


def p26_A21(c: Context) -> np.ndarray:
    """(26): the (2,1) entry of A_O as printed, (g/a) sin(alpha)."""
    return c.g / c.a * c.sn


def p40_lambda_size(n_z: int, n_train: int) -> int:
    """(40): Lambda = diag(lambda_1, ..., lambda_l), indexed by the training points l."""
    return n_train


def p45_u(c: Context) -> np.ndarray:
    return c.T1 * c.v + c.x_dot


def p12_det_condition(c: Context) -> np.ndarray:
    """(12): the print says det Q_S != 0 exactly where cos(alpha) sin(alpha) != 0."""
    return c.cs * c.sn


def p19_c(c: Context) -> np.ndarray:
    n = c.alpha.size
    out = np.zeros((n, 4))
    out[:, 0] = -c.a * c.sn
    out[:, 2] = 1
    return out


#: The printed measurement matrix C of (25) and the order of the measurement vector.
P25_C = np.array([[1, 0, 0, 0, 0], [0, 0, 1, 0, 0]], dtype=float)
P25_Y_ORDER = ("x", "alpha")
#: The printed order of the measurement errors multiplying H_O's columns in (26).
P26_ERROR_ORDER = ("x", "alpha")

#: Every transcription by audit id. Tests may replace an entry to check that the
#: audit notices a corrupted formula.
PRINTED = {
    "12": p12_det_condition,
    "26.A21": p26_A21,
    "40": p40_lambda_size,
    "16.kR1": p16_kR1, "16.kR2": p16_kR2, "16.kR3": p16_kR3, "16.kR4": p16_kR4,
    "19": p19_c,
    "24.kV0": p24_kV0, "24.kV1": p24_kV1, "24.kV2": p24_kV2, "24.kV3": p24_kV3,
    "29.h11": p29_h11, "29.h21": p29_h21, "29.h32": p29_h32, "29.h42": p29_h42,
    "29.h51": p29_h51,
    "30": p30_AOcl,
    "35": p35_kS0, "36": p36_kS1,
    "42": p42_E, "43": p43_Edot, "44": p44_v, "45": p45_u,
}

#: The printed text of each formula, for the audit table.
PRINTED_TEXT = {
    "6": "A(alpha) with A21 = (g/a) si(alpha), A24 = -cos/(a T1); b = [0, cos/(a T1), 0, 1/T1]; e = [0,1,0,0]",
    "8": "c^T = [-a si(alpha), 0, 1, 0]",
    "12": "det Q_S(alpha) != 0 : cos(alpha) sin(alpha) != 0",
    "16.kR1": "T1 (a^2 s_R^4 + 6 sin g a s_R^2 + sin^2 g^2) / (g sin cos)",
    "16.kR2": "-4 a T1 s_R (a s_R^2 + g sin) / (g sin cos)",
    "16.kR3": "-s_R^4 T1 a / (g sin)",
    "16.kR4": "-(4 s_R^3 T1 a + g sin) / (g sin)",
    "18": "P = I: A_R + A_R^T < 0",
    "19": "y = [-a sin(alpha), 0, 1, 0] x",
    "20": "Y/U_FF = (b0 + b1 s + b2 s^2) / N(s)",
    "24.kV0": "k_V0 = k_R3",
    "24.kV1": "k_V1 = k_R4 + 1",
    "24.kV2": "-(sin cos k_R3 a - g sin T1 + cos k_R1) / (g sin)",
    "24.kV3": "-cos (sin k_R4 a + a sin + k_R2) / (g sin)",
    "25": "y = [x, alpha]^T = C x_o, C = [[1,0,0,0,0],[0,0,1,0,0]], x_o = [alpha, alpha_dot, x, x_dot, tau_R]",
    "26": "A_O with A21 = (g/a) sin(alpha); H_O multiplies [x - x_hat, alpha - alpha_hat]",
    "28": "p_O(s) = (s - s_O)^5, s_O < 0, placed by the gains (29)",
    "29.h11": "3 s_O", "29.h21": "(3 a s_O^2 + g sin) / a", "29.h32": "(2 s_O T1 - 1) / T1",
    "29.h42": "(T1^2 s_O^2 - 2 s_O T1 + 1) / T1^2", "29.h51": "s_O^3",
    "30": "A_O,cl with (1,1) = -3 s_O, (2,1) = -3 s_O^2, (3,3) = -(2 s_O T1 - 1)/T1, ...; only (2,4) depends on alpha",
    "35": "k_S0 = -a (sin a k_R3 + k_R1) / (g sin)",
    "36": "k_S1 = -a (sin a k_R4 + a sin + k_R2) / (g sin)",
    "40": "Lambda = diag(lambda_1, ..., lambda_l), l = number of training points",
    "42": "E = m a^2/2 alpha_dot^2 + m g a cos(alpha)",
    "43": "dE/dt = m g a cos(alpha) alpha_dot v",
    "44": "v = -k~ E_tilde [m g a cos(alpha) alpha_dot]^2",
    "45": "u = T1 v + x_dot",
}


__all__ = ["Context", "P25_C", "P25_Y_ORDER", "P26_ERROR_ORDER", "PRINTED", "PRINTED_TEXT",
           "p12_det_condition", "p16_kR1", "p16_kR2", "p16_kR3", "p16_kR4", "p19_c", "p24_kV0",
           "p24_kV1", "p24_kV2", "p24_kV3", "p26_A21", "p29_h11", "p29_h21", "p29_h32", "p29_h42",
           "p29_h51", "p30_AOcl", "p35_kS0", "p36_kS1", "p40_lambda_size", "p42_E", "p43_Edot",
           "p44_v", "p45_u"]
