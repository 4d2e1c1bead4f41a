"""Speed of the closed-loop simulation against a straightforward per-step Python loop.

Measures, in this process:

1. one 12-s tracking run at 1 kHz (observer- and GP-based compensation) with the
   compiled CasADi loop, as a real-time factor and as a ratio against a per-step Python
   loop (numpy right-hand side of (5) with the friction (2), RK4 with the same sub-steps,
   the gains and observer matrices from the CasADi design functions at every sample);
2. 1,000 closed-loop 12-s tracking runs (randomly varied friction, the three modes in
   turn, GP with 300 points) mapped over 2 threads;
3. the whole ``workbench reproduce`` (swing-up, GP training, three tracking runs, the
   alternative GP, the integration check, figures, the one-seed ablation) in a fresh
   process, with a cold and a warm compile cache;
4. the training-pipeline ablation: the RTS smoother over one swing-up (linear in the
   run length) against the dense batch least-squares solution of the same problem on a
   short stretch, and ``workbench reproduce --ablation-seeds 10`` in a fresh process
   (target < 60 s), as a ratio against the per-step Python baseline for its 90
   ablation tracking runs.

Run: ``python benchmarks/bench_sim.py`` (add ``--quick`` for 200 batch runs).
The baseline is the "obvious" implementation; it is a transcription of the model for
comparison only (the product code never evaluates the model outside CasADi).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from workbench.design.derive import functions
from workbench.model.params import Parameters
from workbench.sim import paper_trajectory, simulate_swingup, track, train_gp
from workbench.studies.sweep import tracking_batch


def baseline_track(prm: Parameters, traj, seed: int, n_sub: int = 2):
    """Per-step Python loop, observer-based compensation (numpy RHS, RK4)."""
    g, a, m, T1 = (prm.plant[k] for k in ("g", "a", "m", "T1"))
    b = prm.effects["joint_viscous"]["b"]
    mR0, eps = prm.effects["joint_coulomb"]["m_R0"], prm.effects["joint_coulomb"]["epsilon"]
    u_max = prm.plant["u_max"]
    Ts, Tf = prm.design["sample_time"], prm.design["derivative_filter"]
    p = prm.vector()
    f = functions()
    gains, A_O, b_O, H_O = f.gains, f.A_O, f.b_O, f.H_O

    def rhs(X, u):        # (5) with tau_R = -(b alpha_dot + m_R0 tanh(alpha_dot/eps))/(m a^2)
        al, ad, _x, xd = X
        xdd = (u - xd) / T1
        tauR = -(b * ad + mR0 * math.tanh(ad / eps)) / (m * a * a)
        return np.array([ad, g / a * math.sin(al) + math.cos(al) * xdd / a + tauR, xd, xdd])

    rng = np.random.default_rng(seed)
    n = len(traj.time)
    na = prm.sim["noise_std_alpha"] * rng.standard_normal(n)
    nx = prm.sim["noise_std_x"] * rng.standard_normal(n)
    X = np.array([0.0, 0.0, traj.y_d[0, 0], 0.0])
    xh = np.array([0.0, 0.0, traj.y_d[0, 0], 0.0, 0.0])
    z = 0.0
    C = np.zeros((2, 5))
    C[0, 0] = C[1, 2] = 1
    y = np.zeros(n)
    dt = Ts / n_sub
    for k in range(n):
        al_m, x_m = X[0] + na[k], X[2] + nx[k]
        y[k] = X[2] - a * math.sin(X[0])
        kR, kV, kS, _H = (np.asarray(v).ravel() for v in gains(np.clip(al_m, -1.5, 1.5), p))
        tau = xh[4]
        dtau = (tau - z) / Tf
        z += (1 - math.exp(-Ts / Tf)) * (tau - z)
        u = -kR @ xh[:4] + kV @ traj.y_d[k] + kS[0] * tau + kS[1] * dtau
        u = min(max(u, -u_max), u_max)
        Ao, bo, Ho = (np.asarray(M) for M in (A_O(al_m, p), b_O(al_m, p), H_O(al_m, p)))
        M = Ao - Ho @ C
        d = bo.ravel() * u + Ho @ np.array([al_m, x_m])
        fo = lambda v: M @ v + d  # noqa: E731
        k1 = fo(xh)
        k2 = fo(xh + Ts / 2 * k1)
        k3 = fo(xh + Ts / 2 * k2)
        k4 = fo(xh + Ts * k3)
        xh = xh + Ts / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        for _ in range(n_sub):
            k1 = rhs(X, u)
            k2 = rhs(X + dt / 2 * k1, u)
            k3 = rhs(X + dt / 2 * k2, u)
            k4 = rhs(X + dt * k3, u)
            X = X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def _best(fn, repeat=5):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return min(ts), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="200 batch runs instead of 1000")
    ap.add_argument("--no-reproduce", action="store_true", help="skip the end-to-end timing")
    args = ap.parse_args(argv)
    prm = Parameters.default()
    traj = paper_trajectory(prm)
    T = traj.duration
    print(f"closed loop: {len(traj.time)} samples = {T:.0f} s at {1 / prm.design['sample_time']:.0f} Hz; "
          f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}")

    # ---- baseline
    t0 = time.perf_counter()
    y_base = baseline_track(prm, traj, seed=1)
    t_base = time.perf_counter() - t0
    print(f"baseline per-step Python loop (numpy RHS + RK4): {t_base:.3f} s "
          f"= {T / t_base:.1f}x real time")

    # ---- compiled loop, single runs
    sw = simulate_swingup(prm, seed=0)
    gp = train_gp(sw, n_train=300)
    track(prm, traj, "observer", seed=1)          # compile / warm up
    track(prm, traj, "gp", gp=gp, seed=1)
    t_obs, r_obs = _best(lambda: track(prm, traj, "observer", seed=1))
    t_gp, _r = _best(lambda: track(prm, traj, "gp", gp=gp, seed=1))
    dy = np.abs(r_obs.outputs - y_base).max()
    for name, t in (("observer-based compensation", t_obs), ("GP-based compensation (300 points)", t_gp)):
        print(f"compiled loop, 12-s run, {name}: {1e3 * t:.1f} ms = {T / t:.0f}x real time "
              f"(target >= 200x); ratio vs baseline {t_base / t:.0f}x")
    print(f"  same run, compiled vs baseline: max |y difference| = {dy:.2e} m "
          "(baseline observer uses RK4 instead of the exact ZOH step)")

    # ---- 1000 runs
    n_runs = 200 if args.quick else 1000
    tracking_batch(prm, 16, gp=gp, seed=0)        # warm-up (map construction)
    t0 = time.perf_counter()
    out = tracking_batch(prm, n_runs, gp=gp, seed=0, batch=16, n_threads=2)
    t_batch = time.perf_counter() - t0
    print(f"{n_runs} closed-loop 12-s runs (friction varied +-20 %, modes none/observer/gp, "
          f"GP 300 points), map over 2 threads: {t_batch:.1f} s "
          f"(target 1,000 runs < 120 s); {1e3 * t_batch / n_runs:.1f} ms per run; "
          f"ratio vs baseline {t_base * n_runs / t_batch:.0f}x; diverged {out['n_diverged']}")

    # ---- smoother
    from workbench.sim.smoother import batch_solution, discretise, rts_smooth, smooth_swingup
    from workbench.sim.smoother import DEFAULT_Q, measurement_covariance

    t_sm, sm = _best(lambda: smooth_swingup(sw, prm), repeat=3)
    n_sw = sm.info["n_samples"]
    print(f"RTS smoother over the swing-up ({n_sw} samples): {1e3 * t_sm:.0f} ms; tau_R rmse "
          f"{sm.info['tau_rmse']:.4f} rad/s^2 (observer {sm.info['observer_tau_rmse']:.4f})")
    n_short = 150
    rec = sw.record
    al, xm, u = rec["alpha_m"][:n_short], rec["x_m"][:n_short], rec["u"][:n_short]
    Ad, Bd, Qd = discretise(prm, al, prm.design["sample_time"], DEFAULT_Q)
    args_ = (Ad, Bd, Qd, u, np.column_stack([al, xm]), measurement_covariance(prm),
             np.array([al[0], 0, xm[0], 0, 0]), np.diag([1e-6, 1, 1e-6, 1, 1]))
    t_r, _o = _best(lambda: rts_smooth(*args_), repeat=3)
    t_b, _o = _best(lambda: batch_solution(*args_), repeat=1)
    print(f"  on {n_short} samples: RTS {1e3 * t_r:.1f} ms, dense batch least squares "
          f"{1e3 * t_b:.0f} ms (ratio {t_b / t_r:.0f}x; the batch cost grows with N^3)")

    # ---- end to end
    if not args.no_reproduce:
        for label, cache in (("cold compile cache", tempfile.mkdtemp(prefix="wb_cache_")),
                             ("warm compile cache", None)):
            env = dict(os.environ)
            if cache:
                env["WORKBENCH_CACHE"] = cache
            outdir = tempfile.mkdtemp(prefix="wb_repro_")
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "workbench", "reproduce", "--out", outdir],
                           check=True, env=env, capture_output=True)
            t = time.perf_counter() - t0
            print(f"workbench reproduce (fresh process, {label}, figures included, one-seed "
                  f"ablation): {t:.1f} s (target < 20 s)")
        from workbench.studies.experiment import ABLATION_ROWS

        outdir = tempfile.mkdtemp(prefix="wb_repro_")
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "workbench", "reproduce", "--out", outdir,
                        "--ablation-seeds", "10"], check=True, capture_output=True)
        t = time.perf_counter() - t0
        n_abl = 10 * len(ABLATION_ROWS)
        print(f"workbench reproduce --ablation-seeds 10 (fresh process, warm cache, figures "
              f"included): {t:.1f} s (target < 60 s); its {n_abl} ablation tracking runs "
              f"alone would take {n_abl * t_base:.0f} s with the baseline loop (ratio "
              f"{n_abl * t_base / t:.1f}x for the whole command); load average now "
              f"{os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
