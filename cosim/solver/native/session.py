"""The native session: one IDA instance behind the C driver's handle (:class:`NativeSession`), and
the loaded driver+model library that opens sessions (:class:`NativeModel`, made by
:func:`cosim.solver.native.build.build`)."""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from cosim.solver.native import library
from cosim.solver.native.library import NativeUnavailable, arr, block_plan_struct

class NativeModel:
    """A loaded driver+model shared library."""

    def __init__(self, lib: ctypes.CDLL, path: Path, key: str, cached: bool,
                 build_seconds: float = 0.0, compile_seconds: float = 0.0):
        self._lib = lib
        self.path = Path(path)
        self.key = key
        self.cached = cached
        self.build_seconds = build_seconds
        self.compile_seconds = compile_seconds
        self.status = library.status_codes(lib)

    def __repr__(self):
        return (f"NativeModel(path={str(self.path)!r}, cached={self.cached}, "
                f"build_seconds={self.build_seconds:.3f})")

    def session(self, problem) -> "NativeSession":
        return NativeSession(self, problem)

    def dense_solve(self, a, b) -> tuple[np.ndarray, np.ndarray]:
        """x = A^-1 b by the driver's dense solver (SUNDIALS' LU, solved over its nonzeros), and the
        same by SUNDlsMat_denseGETRS on the same factors (one factorization outside IDA); raises
        ValueError if A is singular."""
        a = np.asarray(a, dtype=np.float64)
        n = a.shape[0]
        if a.shape != (n, n) or np.shape(b) != (n,):
            raise ValueError(f"expected an n x n matrix and n values, got {a.shape} and {np.shape(b)}")
        cols, rhs = arr(a.T.copy(), np.float64), arr(b, np.float64)   # column-major
        x, x_ref = np.zeros(n), np.zeros(n)
        fn = self._lib.cosim_dense_check
        fn.restype = ctypes.c_int
        flag = fn(ctypes.c_int(n), cols.ctypes.data_as(ctypes.c_void_p), rhs.ctypes.data_as(ctypes.c_void_p),
                  x.ctypes.data_as(ctypes.c_void_p), x_ref.ctypes.data_as(ctypes.c_void_p))
        if flag != 0:
            raise ValueError(f"dense solver: factorization failed (flag {flag}; 808 = singular)")
        return x, x_ref

    def block_solve(self, plan, values, b) -> np.ndarray:
        """x = A^-1 b by the driver's bordered block solver (one setup, one solve, outside IDA), for
        the matrix of the plan's pattern with CSC values ``values``; raises ValueError if singular."""
        keep = {}

        def buf(name, a, dtype):
            keep[name] = arr(a, dtype)
            return keep[name].ctypes.data

        st = block_plan_struct(plan, buf)
        vals, rhs = arr(values, np.float64), arr(b, np.float64)
        x = np.zeros(plan.n)
        fn = self._lib.cosim_block_check
        fn.restype = ctypes.c_int
        flag = fn(ctypes.byref(st), ctypes.c_int(len(vals)), vals.ctypes.data_as(ctypes.c_void_p),
                  rhs.ctypes.data_as(ctypes.c_void_p), x.ctypes.data_as(ctypes.c_void_p))
        if flag != 0:
            raise ValueError(f"block solver: setup or solve failed (flag {flag}; 808 = singular block)")
        return x


class NativeSession:
    """One IDA instance behind the driver's handle, advanced in chunks of output rows.

    ``problem`` is a :class:`cosim.solver.problem.Problem` (the arrays the driver needs, shared with
    the reference backend).
    """

    def __init__(self, model: NativeModel, problem):
        self.model = model
        self.lib = model._lib
        self.problem = problem
        self.n = problem.n
        self.n_modes = problem.n_modes
        self.n_outputs = problem.n_outputs
        self.status = model.status
        self._handle = None
        self._keep = {}
        self._pb = library.problem_struct(problem, self._keep)
        st = library.Stats()
        handle = self.lib.cosim_create(ctypes.byref(self._pb), ctypes.byref(st))
        if not handle:
            raise NativeUnavailable(f"cannot create the IDA instance: {st.message.decode('utf-8', 'replace')}")
        self._handle = handle
        self._ev_cap = max(256, 4 * (problem.n_root_events + len(problem.te_time) + 2))

    # -- driving ----------------------------------------------------------------------------
    def start(self, y0, yp0, mode0) -> int:
        y0 = arr(y0, np.float64).copy()
        yp0 = arr(yp0, np.float64).copy()
        m0 = arr(mode0, np.int32).copy()
        return self.lib.cosim_start(self._handle, y0.ctypes.data, yp0.ctypes.data, m0.ctypes.data)

    def advance(self, max_rows: int) -> dict:
        return library.advance(self.lib, self._handle, max(1, int(max_rows)), self.n, self.n_modes, self._ev_cap)

    def stats(self) -> dict:
        st = library.Stats()
        self.lib.cosim_get_stats(self._handle, ctypes.byref(st))
        out = {f: getattr(st, f) for f in library.STAT_FIELDS}
        out["message"] = st.message.decode("utf-8", "replace")
        return out

    def set_params(self, params, nominal, row_nominal) -> None:
        p, nom, rn = arr(params, np.float64), arr(nominal, np.float64), arr(row_nominal, np.float64)
        self.lib.cosim_set_params(self._handle, p.ctypes.data, nom.ctypes.data, rn.ctypes.data)

    def state(self):
        t = ctypes.c_double(0.0)
        y, yp = np.empty(self.n), np.empty(self.n)
        m = np.zeros(max(self.n_modes, 1), np.int32)
        self.lib.cosim_get_state(self._handle, ctypes.byref(t), y.ctypes.data, yp.ctypes.data, m.ctypes.data)
        return t.value, y, yp, m[:self.n_modes]

    def outputs(self, t, y, yp, modes, want) -> np.ndarray:
        nt = len(t)
        out = np.full((nt, max(self.n_outputs, 1)), np.nan)
        if nt == 0 or self.n_outputs == 0:
            return out[:, :self.n_outputs]
        t = arr(t, np.float64)
        y = np.ascontiguousarray(y, np.float64)
        yp = np.ascontiguousarray(yp, np.float64)
        m = np.ascontiguousarray(modes, np.int32) if self.n_modes else np.zeros((nt, 1), np.int32)
        w = arr(want, np.int32)
        self.lib.cosim_outputs_rows(self._handle, nt, t.ctypes.data, y.ctypes.data, yp.ctypes.data,
                                    m.ctypes.data, w.ctypes.data, out.ctypes.data)
        return out

    def residual(self, t, y, yp) -> np.ndarray:
        res = np.empty(self.n)
        y, yp = arr(y, np.float64), arr(yp, np.float64)
        self.lib.cosim_eval_residual(self._handle, float(t), y.ctypes.data, yp.ctypes.data, res.ctypes.data)
        return res

    def jacobian(self, t, y, yp, cj) -> np.ndarray:
        jv = np.empty(max(self.problem.nnz, 1))
        y, yp = arr(y, np.float64), arr(yp, np.float64)
        self.lib.cosim_eval_jacobian(self._handle, float(t), y.ctypes.data, yp.ctypes.data, float(cj),
                                     jv.ctypes.data)
        return jv[:self.problem.nnz]

    def close(self) -> None:
        if self._handle:
            self.lib.cosim_free(self._handle)
            self._handle = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass


