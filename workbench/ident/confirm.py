"""Held-out confirmation: a finding counts only if it predicts data it was not fitted on.

The run is cut into alternating blocks: even blocks train (every fit of the diagnose
loop uses only them), odd blocks are held out. A block is at least ``block_s`` long
and, with a k-step-prediction horizon, a whole number of prediction windows, so every
window lies entirely in one part (the window's initial state is estimated from the
window itself in both models).

A candidate is confirmed when its weighted squared error on the held-out blocks is
lower than the current model's, tested one-sided over the held-out blocks by a
t-test on the per-block change (:func:`scipy.stats.ttest_1samp`) and a Wilcoxon
signed-rank test (:func:`scipy.stats.wilcoxon`), Bonferroni-combined
(``p = 2 min(p_t, p_wilcoxon)``): with a white residual under the current model (the
model is the truth) the blocks are independent, and a parameter fitted to the training
blocks' noise cannot lower the held-out error on average, so the test keeps its level;
a real effect lowers the error on every block that excites it. The signed-rank test
replaced a sign test: a balancing log excites an actuator fault only while the carriage
moves, and the hold phase's blocks, where neither model errs, changed by noise-sized
amounts of either sign that the sign test counted as much as the large gains (on commit
539f11a, ``diagnose(auto=True)`` of ``truth_run("upright_none", 205000, "actuator_lag",
0, rates=(200, 500), min_s=10, max_s=30, max_samples=5000)``: 12 of 15 blocks far
better, 3 worse by less than 1 % of the largest gain, sign test p = 0.018, signed-rank
p = 0.0004 on the same blocks; the JSON records ``blocks_improved`` and both p-values of
every step).
"""

from __future__ import annotations

from collections.abc import Sequence

from dataclasses import dataclass

import numpy as np
from scipy import stats

from workbench.errors import OptionError
from workbench.ident.problem import FitResult, Horizon

HELDOUT_ALPHA = 0.005
BLOCK_S = 0.2
MIN_BLOCKS = 6


@dataclass
class Split:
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


def split(n: int, dt: float, horizon: Horizon, block_s: float = BLOCK_S) -> Split:
    """Alternating training and held-out blocks of a run of ``n`` samples.

    Raises
    ------
    OptionError
        A run too short for ``2 * MIN_BLOCKS`` blocks of at least 10 samples.
    """
    L = max(10, int(round(block_s / dt)))
    if horizon.kind == "prediction":
        k = int(horizon.k)
        L = k * max(1, int(round(L / k)))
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


def confirm(before: FitResult, after: FitResult, channels: Sequence[int], weights: np.ndarray,
            sp: Split,
            alpha: float = HELDOUT_ALPHA) -> dict:
    """Held-out test of ``after`` against ``before``.

    Returns
    -------
    dict
        ``before``, ``after`` (mean weighted squared error on the held-out blocks),
        ``relative_change``, ``t``, ``p_value``, ``n_blocks``, ``alpha`` and
        ``confirmed`` (``p_value < alpha`` and the error fell).
    """
    if not 0 < alpha < 1:
        raise OptionError(f"alpha = {alpha!r}; expected 0 < alpha < 1")
    w = np.asarray(weights, float)
    rb = (before.residuals[:, channels] / w[None, :]) ** 2
    ra = (after.residuals[:, channels] / w[None, :]) ** 2
    d = (ra - rb).sum(axis=1)
    ids = sp.block[sp.test]
    db = np.bincount(ids, weights=d[sp.test])[np.unique(ids)]
    e_b = heldout_error(before, channels, w, sp.test)
    e_a = heldout_error(after, channels, w, sp.test)
    n_less = int(np.sum(db < 0))
    if np.all(db == 0):
        t, p_t, p_s = 0.0, 1.0, 1.0
    else:
        res = stats.ttest_1samp(db, 0.0, alternative="less")
        t, p_t = float(res.statistic), float(res.pvalue)
        p_s = float(stats.wilcoxon(db, alternative="less").pvalue)
    # Bonferroni over the two tests: the t-test sees a large mean gain, the signed-rank
    # test a gain on most blocks however unequal (a swing that decays, a log that moves
    # the carriage only now and then)
    pv = min(1.0, 2.0 * min(p_t, p_s))
    return {"before": e_b, "after": e_a,
            "relative_change": float(e_a / e_b - 1.0) if e_b > 0 else float("nan"),
            "t": t, "p_t": p_t, "blocks_improved": n_less, "p_wilcoxon": p_s,
            "p_value": pv, "n_blocks": int(db.size), "alpha": alpha,
            "confirmed": bool(pv < alpha and e_a < e_b)}


__all__ = ["BLOCK_S", "HELDOUT_ALPHA", "MIN_BLOCKS", "Split", "confirm", "heldout_error", "split"]
