"""Benchmark: derive all gains, then evaluate them on 10^5 angles.

Prints the derivation time and the evaluation time per angle of the workbench's
CasADi functions against a plain NumPy evaluation of the same formulas (the
derivation's compact SymPy form, lambdified to NumPy, with si(alpha) = np.sinc(alpha/pi)),
in the same process. The target is a ratio of at most 3.

Run: python benchmarks/bench_gains.py [--n 100000] [--repeat 7]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import sympy as sp


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()

    t0 = time.perf_counter()
    from workbench.design import derive
    from workbench.design import gains
    from workbench.model.expr import sympy_names
    from workbench.model.params import PARAM_NAMES, Parameters

    derive.raw_derivation()
    t_raw = time.perf_counter() - t0
    derive.compact_derivation()
    derive.functions()
    t_all = time.perf_counter() - t0

    prm = Parameters.default()
    alpha = np.linspace(-1.5, 1.5, args.n)
    gains(alpha[:10], prm)  # JIT compile once, outside the timing
    t_compile = time.perf_counter() - t0 - t_all

    # NumPy baseline: the same compact formulas, lambdified
    names, _si = sympy_names()
    S, C = names["si_alpha"], names["cos_alpha"]
    syms = [names[k] for k in PARAM_NAMES]
    exprs = []
    for key in ("k_R", "k_V", "k_S", "H_O"):
        M = derive.compact_derivation()[key]
        exprs += [M[i, j] for i in range(M.rows) for j in range(M.cols)]
    fn = sp.lambdify([S, C, *syms], exprs, modules="numpy")
    pv = prm.vector()

    def numpy_eval():
        s = np.sinc(alpha / np.pi)
        c = np.cos(alpha)
        out = fn(s, c, *pv)
        k_R = np.column_stack([np.broadcast_to(v, alpha.shape) for v in out[0:4]])
        k_V = np.column_stack([np.broadcast_to(v, alpha.shape) for v in out[4:8]])
        k_S = np.column_stack([np.broadcast_to(v, alpha.shape) for v in out[8:10]])
        H = np.stack([np.broadcast_to(v, alpha.shape) for v in out[10:20]], axis=1).reshape(-1, 5, 2)
        return k_R, k_V, k_S, H

    g = gains(alpha, prm)
    ref = numpy_eval()
    err = max(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-12)) for a, b in
              zip((g.k_R, g.k_V, g.k_S, g.H_O), ref))
    t_cas = best_of(lambda: gains(alpha, prm), args.repeat)
    t_np = best_of(numpy_eval, args.repeat)

    print(f"derivation (CasADi)           : {t_raw:8.3f} s")
    print(f"derivation + simplification   : {t_all:8.3f} s  (incl. SymPy cancel/factor)")
    print(f"JIT compilation (first call)  : {t_compile:8.3f} s")
    print(f"evaluation on {args.n} angles (k_R, k_V, k_S, H_O; best of {args.repeat}):")
    print(f"  workbench (CasADi)          : {t_cas * 1e3:8.2f} ms  = {t_cas / args.n * 1e9:7.1f} ns/angle")
    print(f"  plain NumPy, same formulas  : {t_np * 1e3:8.2f} ms  = {t_np / args.n * 1e9:7.1f} ns/angle")
    print(f"  ratio workbench / NumPy     : {t_cas / t_np:8.2f}  (target <= 3)")
    print(f"  max relative difference     : {err:.2e}")


if __name__ == "__main__":
    main()
