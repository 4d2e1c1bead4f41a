"""Trajectory planning: smooth rest-to-rest sideways moves of the end mass.

The feedforward (21)/(24) needs the desired output y_d and its first three time
derivatives. Each move uses the septic "smoothstep" polynomial

    sigma(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7,   0 <= tau <= 1,

whose first three derivatives vanish at both ends, so y_d, y_d', y_d'' and y_d''' are
continuous across the start and the end of every move (only y_d'''' jumps, which the
controller does not use).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any
from collections.abc import Sequence

import numpy as np

from workbench.errors import DomainError
from workbench.model.params import Parameters
from workbench.validate import check_type

if TYPE_CHECKING:      # annotations only
    import casadi as ca


def smoothstep(tau: np.ndarray | ca.SX | float) -> tuple[Any, Any, Any, Any]:
    """sigma(tau) and its first three derivatives with respect to tau.

    Pure arithmetic, so it works on numpy arrays and on CasADi expressions alike; the
    caller clips ``tau`` to [0, 1].

    Returns
    -------
    tuple
        (sigma, sigma', sigma'', sigma''') at ``tau``.
    """
    t2 = tau * tau
    t3 = t2 * tau
    t4 = t3 * tau
    s0 = t4 * (35 - 84 * tau + 70 * t2 - 20 * t3)
    s1 = t3 * (140 - 420 * tau + 420 * t2 - 140 * t3)
    s2 = t2 * (420 - 1680 * tau + 2100 * t2 - 840 * t3)
    s3 = tau * (840 - 5040 * tau + 8400 * t2 - 4200 * t3)
    return s0, s1, s2, s3


@dataclass(frozen=True)
class Move:
    """One rest-to-rest move of y_d from ``y_from`` to ``y_to`` [m], starting at
    ``t_start`` [s] and lasting ``duration`` [s]."""

    t_start: float
    duration: float
    y_from: float
    y_to: float


@dataclass
class Trajectory:
    """A desired output trajectory sampled at the controller's sample instants.

    Attributes
    ----------
    time : numpy.ndarray, shape (N,)
        Sample instants [s], starting at 0.
    y_d : numpy.ndarray, shape (N, 4)
        y_d [m] and its first three derivatives [m/s, m/s^2, m/s^3].
    moves : tuple of Move
    sample_time : float
        [s]
    speed : float
        Time-scale factor the trajectory was planned with (1 = nominal).
    """

    time: np.ndarray
    y_d: np.ndarray
    moves: tuple[Move, ...] = field(default_factory=tuple)
    sample_time: float = 1e-3
    speed: float = 1.0

    @property
    def duration(self) -> float:
        """Length of the trajectory [s]."""
        return float(len(self.time) * self.sample_time)


def plan(moves: Sequence[Move], duration: float, sample_time: float, y0: float = 0.0) -> Trajectory:
    """Sample a sequence of non-overlapping rest-to-rest moves.

    Parameters
    ----------
    moves : sequence of Move
        In time order; each ``y_from`` must equal the previous ``y_to`` (or ``y0``).
    duration : float
        Length of the trajectory [s]; N = round(duration / sample_time) samples.
    sample_time : float
        [s]
    y0 : float
        Initial rest position [m].

    Raises
    ------
    DomainError
        Overlapping or discontinuous moves, non-positive durations, moves beyond the end.
    """
    if not (np.isfinite(duration) and duration > 0 and sample_time > 0):
        raise DomainError(f"duration = {duration!r} s and sample_time = {sample_time!r} s "
                          "must be positive and finite")
    n = int(round(duration / sample_time))
    t = np.arange(n) * sample_time
    yd = np.zeros((n, 4))
    yd[:, 0] = y0
    last_end, last_y = 0.0, y0
    for mv in moves:
        check_type(mv, Move, "moves must be Move objects")
        if mv.duration <= 0:
            raise DomainError(f"move {mv} has duration {mv.duration!r} s; expected > 0")
        if mv.t_start < last_end - 1e-12:
            raise DomainError(f"move {mv} starts at {mv.t_start} s before the previous one "
                              f"ends at {last_end} s")
        if abs(mv.y_from - last_y) > 1e-12:
            raise DomainError(f"move {mv} starts at y = {mv.y_from} m, but y_d is {last_y} m")
        if mv.t_start + mv.duration > duration + 1e-9:
            raise DomainError(f"move {mv} ends after the trajectory's end {duration} s")
        tau = np.clip((t - mv.t_start) / mv.duration, 0.0, 1.0)
        s = smoothstep(tau)
        d = mv.y_to - mv.y_from
        active = t >= mv.t_start
        yd[active, 0] = mv.y_from + d * s[0][active]
        for j in (1, 2, 3):
            yd[active, j] = d * s[j][active] / mv.duration ** j
        last_end, last_y = mv.t_start + mv.duration, mv.y_to
    return Trajectory(time=t, y_d=yd, moves=tuple(moves), sample_time=sample_time)


#: The nominal sideways moves (start [s], duration [s], target [m] in units of the
#: amplitude), after a 1-s settling hold, in the spirit of the paper's Fig. 6.
NOMINAL_MOVES: tuple[tuple[float, float, float], ...] = (
    (0.0, 2.0, 1.0), (4.0, 3.0, -1.0), (8.5, 2.0, 0.0))
SETTLE_TIME = 1.0
NOMINAL_DURATION = 12.0


def paper_trajectory(params: Parameters | None = None, speed: float = 1.0,
                     amplitude: float = 0.3) -> Trajectory:
    """The nominal tracking task: y_d moves 0 -> +A -> -A -> 0 with holds.

    At ``speed`` = 1 it lasts 12 s: 1 s hold, 0 -> A in 2 s, hold, A -> -A in 3 s, hold,
    -A -> 0 in 2 s, 0.5 s hold. ``speed`` > 1 compresses everything after the first
    second by that factor (peak acceleration grows with speed^2).

    Parameters
    ----------
    params : Parameters, optional
        For the sample time and the rail length (default set when omitted).
    speed : float
        Time-scale factor (> 0).
    amplitude : float
        A [m]; must be below half the rail length.

    Raises
    ------
    DomainError
        Non-positive speed, or an amplitude that does not fit on the rail.
    """
    prm = Parameters.default() if params is None else params
    if not (np.isfinite(speed) and speed > 0):
        raise DomainError(f"speed = {speed!r} must be a positive number")
    half = prm.plant["rail_length"] / 2
    if not (np.isfinite(amplitude) and 0 <= amplitude < 0.8 * half):
        raise DomainError(f"amplitude = {amplitude!r} m must lie in [0, {0.8 * half:.3g}) m "
                          f"(80 % of the rail half-length {half:.3g} m)")
    moves, y = [], 0.0
    for start, dur, target in NOMINAL_MOVES:
        moves.append(Move(SETTLE_TIME + start / speed, dur / speed, y, target * amplitude))
        y = target * amplitude
    total = SETTLE_TIME + (NOMINAL_DURATION - SETTLE_TIME) / speed
    traj = plan(moves, total, prm.design["sample_time"])
    traj.speed = float(speed)
    return traj


__all__ = ["Move", "Trajectory", "plan", "paper_trajectory", "smoothstep", "NOMINAL_MOVES"]
