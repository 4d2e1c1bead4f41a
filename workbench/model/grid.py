"""Fast evaluation of a CasADi function on many points at once.

A :class:`GridEvaluator` wraps ``f(x, p)`` with a scalar or vector first input and a
parameter vector ``p``. It maps ``f`` over fixed-size chunks of points and evaluates
them through CasADi's zero-copy buffers, so no per-point Python work and no
DM conversion happen. When a C compiler is available the mapped function is compiled to
machine code once and cached on disk (:mod:`workbench.model.compile`; set
``WORKBENCH_JIT=0`` to use CasADi's virtual machine instead); both paths compute the
same expressions.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.model.compile import compiled, compiler_available

CHUNK = 4096


class GridEvaluator:
    """Evaluate ``f(x, p)`` for N values of ``x`` and one ``p``.

    Parameters
    ----------
    f : casadi.Function
        Two inputs: ``x`` of shape (n_x, 1) and ``p`` of shape (n_p, 1).
    jit : bool, optional
        Compile ``f`` to machine code (default: :func:`~workbench.model.compile.compiler_available`).
    """

    def __init__(self, f: ca.Function, jit: bool | None = None):
        self.f = f
        self.jit = compiler_available() if jit is None else jit
        self._mapped = None

    def _compiled(self) -> ca.Function:
        if self._mapped is None:
            fm = self.f.map(CHUNK, "serial")
            # machine code cached on disk (workbench.model.compile); the VM otherwise
            self._mapped = compiled(fm) if self.jit else fm
        return self._mapped

    def __call__(self, x: np.ndarray, p: np.ndarray) -> list[np.ndarray]:
        """Evaluate on all points.

        Parameters
        ----------
        x : numpy.ndarray, shape (N,) or (N, n_x)
        p : numpy.ndarray, shape (n_p,)

        Returns
        -------
        list of numpy.ndarray, one per output, each of shape (N, rows, cols)
        """
        fm = self._compiled()
        f = self.f
        x = np.asarray(x, dtype=float)
        n = x.shape[0]
        nx = f.nnz_in(0)
        xin = x.reshape(n, nx)
        buf, run = fm.buffer()
        xb = np.zeros(CHUNK * nx)
        pb = np.tile(np.asarray(p, dtype=float).reshape(-1), CHUNK)
        outs = [np.zeros(fm.nnz_out(i)) for i in range(fm.n_out())]
        buf.set_arg(0, memoryview(xb))
        buf.set_arg(1, memoryview(pb))
        for i, o in enumerate(outs):
            buf.set_res(i, memoryview(o))
        shapes = [(f.size1_out(i), f.size2_out(i)) for i in range(f.n_out())]
        dense = [f.sparsity_out(i).is_dense() for i in range(f.n_out())]
        res = [np.zeros((n, r, c)) for r, c in shapes]
        for start in range(0, n, CHUNK):
            m = min(CHUNK, n - start)
            xb[: m * nx] = xin[start:start + m].ravel()
            run()
            for i, (r, c) in enumerate(shapes):
                if dense[i]:
                    # column-major per point, points side by side: (r, CHUNK*c)
                    blk = outs[i].reshape(CHUNK, c, r)[:m]
                    res[i][start:start + m] = np.transpose(blk, (0, 2, 1))
                else:
                    sp_ = f.sparsity_out(i)
                    rows, cols = sp_.get_triplet()
                    blk = outs[i].reshape(CHUNK, sp_.nnz())[:m]
                    res[i][start:start + m, rows, cols] = blk
        return res


__all__ = ["CHUNK", "GridEvaluator"]
