"""Held-out confirmation: a finding counts only if it predicts data it was not fitted on.

The run is cut into alternating blocks: even blocks train (every fit of the diagnose
loop uses only them), odd blocks are held out. A block is at least ``block_s`` long
and, with a k-step-prediction horizon, a whole number of prediction windows, so every
window lies entirely in one part (the window's initial state is estimated from the
window itself in both models).

A candidate is confirmed when its weighted squared error on the held-out blocks is
lower than the current model's, tested one-sided over the held-out blocks by a sign-flip
permutation test of the mean per-block change (:func:`scipy.stats.permutation_test`,
exact over all 2^n sign patterns up to :data:`PERM_EXACT_BLOCKS` blocks, else
:data:`PERM_RESAMPLES` random patterns from the seeded generator :data:`PERM_SEED`): with
a white residual under the current model (the model is the truth) the blocks are
independent and a parameter fitted to the training blocks' noise cannot lower the
held-out error on average, so the per-block change is symmetric about zero and the test
keeps its level exactly; a real effect lowers the error on every block that excites it.
The t-test and the Wilcoxon signed-rank test are still recorded (``p_t``,
``p_wilcoxon``). They decided before, Bonferroni-combined (``p = 2 min(p_t, p_w)``), which
is conservative by up to a factor 2: on 10 s balancing runs (15 held-out blocks) a
subtle extra lag and a 40 % wrong T1 were refused at p = 0.011 and 0.0067 (t 0.0061 and
0.0052, signed-rank 0.0055 and 0.0034), the sign-flip test gives 0.0017 and 0.0016
(``diagnose(auto=True, max_steps=2)`` of ``truth_run("upright_none", 205104,
"actuator_lag", 1, rates=(200, 500), min_s=10, max_s=30, max_samples=5000)`` and of seed
262005 with ``wrong=("T1", 1.4)``). The signed-rank test had replaced a sign test, which
counted the hold phase's noise-sized changes as much as the large gains while the
carriage moves; the sign-flip test weighs every block by its change, as the mean does.

On a closed-loop log the test above is not enough. The quantisation error of a balancing
angle is a function of the angle, correlated over many samples, and the controller feeds
it back into the logged input, so a wrong model can predict part of it from the input,
on held-out blocks as well: on a 30 s balancing log at 1 kHz from a 1240-count encoder
whose model is the truth, a rod inertia lowered the held-out error by 8.7 % (p = 0.0042).
It did so by predicting angles outside the measured quantisation cells more often: the
part of the residual beyond half a step (:func:`beyond_resolution`) rose by 6 %, at p =
1.5e-05. With ``steps``, :func:`confirm` refuses such a candidate (the diagnose loop gives
them on k-step-prediction runs: ``diagnose(meas, model, auto=True, max_steps=2)`` of
``truth_run("upright_none", 200025, rates=[1000.0], min_s=30, max_s=30,
max_samples=30000)``).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from workbench.errors import OptionError
from workbench.ident.fitting.problem import FitResult, Horizon
from workbench.protocol import ResultProtocol

HELDOUT_ALPHA = 0.005
BLOCK_S = 0.2
MIN_BLOCKS = 6
#: held-out blocks a run is given where blocks down to BLOCK_S / 2 allow it: twelve
#: blocks of 0.2 s (a 5 s swing) reach p < 0.005 only if 11 or 12 improve, and a real
#: swing's blocks are unequal (10 of 12 improved, p = 0.016); 24 blocks of 0.1 s. The
#: runs of 10 s and more keep their 0.2 s blocks. ``python analyses/heldout_short.py``
#: measures both designs on seeded 5 s free swings (null and hidden dry friction)
TARGET_BLOCKS = 24
#: the sign-flip test enumerates every sign pattern up to this many held-out blocks
PERM_EXACT_BLOCKS = 16
#: random sign patterns beyond that, from a generator seeded with PERM_SEED
PERM_RESAMPLES = 2 ** PERM_EXACT_BLOCKS
PERM_SEED = 0
#: sign patterns times blocks evaluated at once (float64: 2 MB per array): without a
#: batch scipy holds all PERM_RESAMPLES patterns of every block at once: arrays of
#: 65536 x 1500 float64 (786 MB each) for the 1500 held-out blocks of a 10-minute log
#: at 1 kHz; the batches give the same p-value
PERM_BATCH_ELEMENTS = 2 ** 18


@dataclass
class Split(ResultProtocol):
    """Training and held-out samples.

    Attributes
    ----------
    train, test : numpy.ndarray of bool, shape (N,)
    block : numpy.ndarray of int, shape (N,)
        Block index of every sample (even: train, odd: held out).
    block_len : int
        Samples per block.
    """

    train: np.ndarray
    test: np.ndarray
    block: np.ndarray
    block_len: int

    def to_dict(self, dt: float) -> dict:
        return {"scheme": "alternating blocks, even train / odd held out",
                "block_s": self.block_len * dt, "n_blocks": int(self.block.max()) + 1,
                "train_samples": int(self.train.sum()), "test_samples": int(self.test.sum())}


def split(n: int, dt: float, horizon: Horizon, block_s: float = BLOCK_S,
          target: int = TARGET_BLOCKS) -> Split:
    """Alternating training and held-out blocks of a run of ``n`` samples.

    Blocks are ``block_s`` long; a run with fewer than ``target`` held-out blocks of that
    length gets blocks of half the length (a 5 s swing: 24 blocks of 0.1 s instead of 12
    of 0.2 s), and a run too short for :data:`MIN_BLOCKS` held-out blocks shorter ones
    still, down to 10 samples.

    Raises
    ------
    OptionError
        A run too short for ``2 * MIN_BLOCKS`` blocks of at least 10 samples.
    """
    L = max(10, int(round(block_s / dt)))
    if horizon.kind == "prediction":
        k = int(horizon.k)
        L = k * max(1, int(round(L / k)))
    # TARGET_BLOCKS held-out blocks where blocks of half the length allow it (a
    # prediction window stays whole)
    half = max(10, L // 2)
    if n // L < 2 * target and n // half >= 2 * MIN_BLOCKS:
        L2 = half if horizon.kind != "prediction" else int(horizon.k) * max(
            1, half // int(horizon.k))
        if L2 >= 10 and L2 < L:
            L = L2
    # at least MIN_BLOCKS held-out blocks
    while n // L < 2 * MIN_BLOCKS and L > 10:
        L = max(10, L // 2)
        if horizon.kind == "prediction":
            L = int(horizon.k) * max(1, L // int(horizon.k))
            if L == int(horizon.k):
                break
    if n // L < 2 * MIN_BLOCKS:
        raise OptionError(f"a run of {n} samples is too short for held-out confirmation: "
                          f"expected at least {2 * MIN_BLOCKS} blocks of {L} samples")
    block = np.arange(n) // L
    train = block % 2 == 0
    return Split(train=train, test=~train, block=block, block_len=L)


def heldout_error(fit: FitResult, channels: Sequence[int], weights: np.ndarray,
                  mask: np.ndarray) -> float:
    """Mean weighted squared residual on ``mask`` (per sample and channel)."""
    r = fit.residuals[mask][:, channels] / weights[None, :]
    return float(np.mean(r ** 2))


def _sign_flip(db: np.ndarray, alternative: str) -> float:
    """One-sided p-value of the mean of the per-block changes ``db`` by sign flips
    (exact up to :data:`PERM_EXACT_BLOCKS` blocks; scipy's random p-value counts the
    observed pattern, so it never falls below ``1 / (PERM_RESAMPLES + 1)``)."""
    from scipy import stats     # scipy.stats: a second of imports, not for compare

    if np.all(db == 0):
        return 1.0
    return float(stats.permutation_test(
        (db,), np.mean, permutation_type="samples", alternative=alternative,
        n_resamples=PERM_RESAMPLES, vectorized=True,
        batch=max(1, PERM_BATCH_ELEMENTS // db.size),
        random_state=np.random.default_rng(PERM_SEED)).pvalue)


def beyond_resolution(residuals: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """The part of each residual beyond half a quantisation step:
    ``sign(r) max(|r| - q/2, 0)`` per channel (``q = 0``: the residual itself).

    A quantised channel tells only the cell of width ``q`` the output lies in; a model
    that predicts a point inside the measured cell is not contradicted by it.

    Parameters
    ----------
    residuals : numpy.ndarray, shape (N, n_channels)
    steps : numpy.ndarray, shape (n_channels,)
        Quantisation step of each channel [its unit], 0 where not quantised.
    """
    h = 0.5 * np.asarray(steps, float)[None, :]
    return np.sign(residuals) * np.maximum(np.abs(residuals) - h, 0.0)


def confirm(before: FitResult, after: FitResult, channels: Sequence[int], weights: np.ndarray,
            sp: Split,
            alpha: float = HELDOUT_ALPHA, steps: np.ndarray | None = None) -> dict:
    """Held-out test of ``after`` against ``before``.

    Parameters
    ----------
    before, after : FitResult
    channels : sequence of int
        Output columns compared.
    weights : numpy.ndarray, shape (len(channels),)
        Scale of each compared output [its unit].
    sp : Split
    alpha : float
        Level of the one-sided tests.
    steps : numpy.ndarray, shape (len(channels),), optional
        Quantisation step of each compared output (0: not quantised). Given, ``after``
        is also refused when its error beyond the encoders' resolution
        (:func:`beyond_resolution`) on the held-out blocks rises significantly (the same
        sign-flip test, the other side, level ``alpha``): on a closed-loop log the
        controller feeds the quantisation error back into the input, so a wrong model
        can predict part of that error from the input; it buys a smaller residual
        inside the measured cells by predicting angles the encoder rules out more often.

    Returns
    -------
    dict
        ``before``, ``after`` (mean weighted squared error on the held-out blocks),
        ``relative_change``, ``t``, ``p_t``, ``p_wilcoxon``, ``blocks_improved``,
        ``p_value`` (the sign-flip test's, which decides) and ``test`` (how it was
        computed), ``n_blocks``, ``alpha``, ``fell`` (``p_value < alpha`` and the error
        fell) and ``confirmed`` (``fell`` and, with ``steps``, the error beyond the
        resolution did not rise significantly); with ``steps`` also
        ``beyond_resolution``: its ``before``, ``after``, ``p_rise`` and ``rose``.
    """
    if not 0 < alpha < 1:
        raise OptionError(f"alpha = {alpha!r}; expected 0 < alpha < 1")
    w = np.asarray(weights, float)
    rb = (before.residuals[:, channels] / w[None, :]) ** 2
    ra = (after.residuals[:, channels] / w[None, :]) ** 2
    d = (ra - rb).sum(axis=1)
    ids = sp.block[sp.test]
    present = np.unique(ids)
    db = np.bincount(ids, weights=d[sp.test])[present]
    e_b = heldout_error(before, channels, w, sp.test)
    e_a = heldout_error(after, channels, w, sp.test)
    n_less = int(np.sum(db < 0))
    exact = db.size <= PERM_EXACT_BLOCKS
    if np.all(db == 0):
        t, p_t, p_s = 0.0, 1.0, 1.0
    else:
        from scipy import stats     # scipy.stats: a second of imports, not for compare

        # the t and Wilcoxon tests are reported beside the sign-flip test that decides;
        # blocks that all change alike make scipy warn of precision loss in the t
        # statistic, which then says only that the change is uniform
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Precision loss occurred",
                                    category=RuntimeWarning)
            res = stats.ttest_1samp(db, 0.0, alternative="less")
        t, p_t = float(res.statistic), float(res.pvalue)
        p_s = float(stats.wilcoxon(db, alternative="less").pvalue)
    # the decision: sign flips of the per-block changes
    pv = _sign_flip(db, "less")
    out = {"before": e_b, "after": e_a,
           "relative_change": float(e_a / e_b - 1.0) if e_b > 0 else float("nan"),
           "t": t, "p_t": p_t, "blocks_improved": n_less, "p_wilcoxon": p_s,
           "p_value": pv, "test": ("sign-flip permutation of the mean block change, "
                                   + (f"exact over 2^{db.size} patterns" if exact else
                                      f"{PERM_RESAMPLES} random patterns, seed {PERM_SEED}")),
           "n_blocks": int(db.size), "alpha": alpha,
           "fell": bool(pv < alpha and e_a < e_b)}
    confirmed = out["fell"]
    if steps is not None:
        try:
            q = np.asarray(steps, float).reshape(-1)
        except (TypeError, ValueError):
            q = np.full(len(channels) + 1, np.nan)   # refused just below
        if q.shape != (len(channels),) or not np.all(np.isfinite(q)) or np.any(q < 0):
            raise OptionError(f"steps = {steps!r}; expected {len(channels)} quantisation "
                              f"steps >= 0, one per compared output")
        zb = (beyond_resolution(before.residuals[:, channels], q) / w[None, :]) ** 2
        za = (beyond_resolution(after.residuals[:, channels], q) / w[None, :]) ** 2
        dz = np.bincount(ids, weights=(za - zb).sum(axis=1)[sp.test])[present]
        zb_m = float(np.mean(zb[sp.test]))
        za_m = float(np.mean(za[sp.test]))
        p_rise = _sign_flip(dz, "greater")
        rose = bool(p_rise < alpha and za_m > zb_m)
        out["beyond_resolution"] = {"steps": [float(v) for v in q], "before": zb_m,
                                    "after": za_m, "p_rise": p_rise, "rose": rose}
        confirmed = confirmed and not rose
    out["confirmed"] = confirmed
    return out


__all__ = ["BLOCK_S", "HELDOUT_ALPHA", "MIN_BLOCKS", "TARGET_BLOCKS", "PERM_EXACT_BLOCKS", "PERM_RESAMPLES",
           "PERM_SEED", "Split", "beyond_resolution", "confirm", "heldout_error", "split"]
