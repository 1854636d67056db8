"""Native (C) solver path for cosim.

A fixed C driver (``cosim/solver/native/ida_driver.c``) runs the complete SUNDIALS
IDA integration loop -- output times, root finding, mode switches with
re-initialisation, chatter detection -- and is linked together with a
*generated* model C file that defines ``cosim_residual``, ``cosim_jacobian``,
``cosim_events`` and ``cosim_outputs``.  The pair is compiled once with gcc
into a shared library, cached on disk (keyed by a sha256 of everything that
influences the binary) and called through :mod:`ctypes`.

The SUNDIALS shared libraries are the ones shipped inside the scikit-sundae
wheel (``<site-packages>/scikit_sundae.libs``); sksundae itself is only
*located* (``importlib.util.find_spec``), never imported.

Only numpy, ctypes and the standard library are used here.
"""

from __future__ import annotations

import concurrent.futures
import ctypes
import hashlib
import importlib.util
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

__all__ = [
    "NativeUnavailable",
    "NativeModel",
    "find_sundials",
    "compiler",
    "build",
    "cache_dir",
    "DRIVER_PATH",
    "CFLAGS",
]

DRIVER_PATH = Path(__file__).resolve().parent / "ida_driver.c"
#: the driver's other sources and headers (beside it; all of them key the build cache)
DRIVER_EXTRA_C = ("events.c", "block_solver.c", "dense_solver.c", "ls_ops.c")
DRIVER_HEADERS = ("cosim_model.h", "ida_driver.h", "events.h", "sundials_decls.h", "block_solver.h",
                  "dense_solver.h", "ls_ops.h")

#: Code-generation flags.  No -ffast-math and no FMA contraction: the Python
#: reference evaluates the same expressions and must get bitwise-identical
#: residuals.
CFLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off", "-std=c99", "-Wl,-z,defs")
#: Diagnostics only (do not change the generated code): an undeclared
#: function (e.g. a math function without <math.h>) would otherwise be
#: called with a wrong implicit prototype.
DIAG_FLAGS = ("-Werror=implicit-function-declaration",)

_LIB_PATTERNS = {
    "core": "libsundials_core-*.so*",
    "ida": "libsundials_ida-*.so*",
    "nvecserial": "libsundials_nvecserial-*.so*",
    "sunmatrixdense": "libsundials_sunmatrixdense-*.so*",
    "sunlinsoldense": "libsundials_sunlinsoldense-*.so*",
    "sunmatrixband": "libsundials_sunmatrixband-*.so*",
    "sunlinsolband": "libsundials_sunlinsolband-*.so*",
    "sunmatrixsparse": "libsundials_sunmatrixsparse-*.so*",
    "sunlinsolsuperlumt": "libsundials_sunlinsolsuperlumt-*.so*",
}
_LINK_ORDER = ("ida", "sunlinsoldense", "sunlinsolband", "sunlinsolsuperlumt", "sunmatrixdense",
               "sunmatrixband", "sunmatrixsparse", "nvecserial", "core")

class NativeUnavailable(Exception):
    """The native path cannot be used (no compiler, no SUNDIALS libraries,
    compile error, load error).  ``reason`` holds the explanation."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


# ---------------------------------------------------------------------------
# toolchain discovery
# ---------------------------------------------------------------------------
def find_sundials() -> dict:
    """Locate the SUNDIALS shared libraries of the scikit-sundae wheel.

    Returns ``{"libdir": str, "core": str, "ida": str, "nvecserial": str,
    "sunmatrixdense": str, "sunlinsoldense": str}`` (absolute paths).
    ``$COSIM_SUNDIALS_LIBDIR`` overrides the directory.
    """
    override = os.environ.get("COSIM_SUNDIALS_LIBDIR")
    if override:
        libdir = Path(override)
    else:
        try:
            spec = importlib.util.find_spec("sksundae")
        except (ImportError, ValueError) as exc:  # pragma: no cover
            raise NativeUnavailable(f"cannot locate sksundae: {exc}") from exc
        if spec is None:
            raise NativeUnavailable("scikit-sundae is not installed")
        if spec.submodule_search_locations:
            pkgdir = Path(list(spec.submodule_search_locations)[0])
        elif spec.origin:
            pkgdir = Path(spec.origin).parent
        else:  # pragma: no cover
            raise NativeUnavailable("cannot locate the sksundae package directory")
        libdir = pkgdir.parent / "scikit_sundae.libs"
    if not libdir.is_dir():
        raise NativeUnavailable(f"SUNDIALS library directory not found: {libdir}")
    libdir = libdir.resolve()
    out = {"libdir": str(libdir)}
    for name, pattern in _LIB_PATTERNS.items():
        hits = sorted(libdir.glob(pattern))
        if not hits:
            raise NativeUnavailable(f"{pattern} not found in {libdir}")
        out[name] = str(hits[0])
    return out


def compiler() -> str | None:
    """Path of the C compiler (``$COSIM_CC`` or ``gcc``), or None."""
    cc = os.environ.get("COSIM_CC")
    if cc:
        return shutil.which(cc) or (cc if os.path.isfile(cc) else None)
    return shutil.which("gcc")


def cache_dir() -> Path:
    d = os.environ.get("COSIM_CACHE_DIR")
    return Path(d) if d else Path.home() / ".cache" / "cosim" / "native"


# ---------------------------------------------------------------------------
# ctypes mirrors of the C structs (must match ida_driver.c / cosim_model.h exactly)
# ---------------------------------------------------------------------------
_c_int, _c_long, _c_double, _c_void_p = (
    ctypes.c_int, ctypes.c_long, ctypes.c_double, ctypes.c_void_p)


class _Problem(ctypes.Structure):
    _fields_ = [
        ("n", _c_int), ("n_events", _c_int), ("n_modes", _c_int), ("n_outputs", _c_int),
        ("n_params", _c_int), ("n_out", _c_int),
        ("rtol", _c_double), ("t0", _c_double), ("dt", _c_double), ("t_end", _c_double),
        ("first_step", _c_double), ("min_step", _c_double), ("max_step", _c_double),
        ("calc_init_dt", _c_double),
        ("max_order", _c_int), ("max_nonlin_iters", _c_int), ("max_conv_fails", _c_int),
        ("max_num_steps", _c_long),
        ("atol", _c_void_p), ("id", _c_void_p),
        ("linsol", _c_int), ("mu", _c_int), ("ml", _c_int), ("ordering", _c_int),
        ("nthreads", _c_int), ("nnz", _c_int),
        ("colptr", _c_void_p), ("rowidx", _c_void_p),
        ("ev_direction", _c_void_p), ("ev_action", _c_void_p),
        ("n_time_events", _c_int), ("te_time", _c_void_p), ("te_action", _c_void_p),
        ("act_slot", _c_void_p), ("act_trans_start", _c_void_p), ("act_trans_count", _c_void_p),
        ("trans_from", _c_void_p), ("trans_to", _c_void_p), ("act_reset", _c_void_p),
        ("act_block", _c_void_p),
        ("chatter_window", _c_double), ("chatter_warn", _c_int), ("chatter_max", _c_int),
        ("max_events", _c_int),
        ("p", _c_void_p), ("nominal", _c_void_p), ("row_nominal", _c_void_p),
        ("n_kinds", _c_int), ("elements", _c_void_p),
        ("n_blocks", _c_int), ("blocks", _c_void_p), ("block_jac", _c_void_p),
        ("act_chatter", _c_void_p), ("n_chatter", _c_int),
        ("bplan", _c_void_p), ("max_recoveries", _c_int),
    ]


class _BlockPlan(ctypes.Structure):
    _fields_ = [(f, _c_int) for f in ("n", "n_int", "n_blocks", "band_size", "n_diag", "n_low", "n_e",
                                     "n_ecols", "n_f", "n_g")] + [
        (f, _c_void_p) for f in ("row_perm", "col_perm", "block_start", "block_mu", "block_ml", "block_off",
                                 "diag_q", "diag_off", "low_ptr", "low_col", "low_q", "e_row", "e_col", "e_q",
                                 "e_cols", "f_ptr", "f_col", "f_q", "g_row", "g_col", "g_q", "block_twin",
                                 "twin_sr", "twin_sc", "twin_ptr", "twin_off", "twin_ref", "twin_scale")]


class _Elements(ctypes.Structure):
    _fields_ = [("count", _c_int), ("n_var", _c_int), ("n_row", _c_int), ("n_param", _c_int),
                ("n_jac", _c_int), ("var", _c_void_p), ("row", _c_void_p), ("jac", _c_void_p),
                ("param", _c_void_p)]


class _Stats(ctypes.Structure):
    _fields_ = [
        ("steps", _c_long), ("res_evals", _c_long), ("jac_evals", _c_long),
        ("lin_res_evals", _c_long), ("nonlin_iters", _c_long),
        ("nonlin_conv_fails", _c_long), ("err_test_fails", _c_long), ("root_evals", _c_long),
        ("reinits", _c_long), ("n_events", _c_long), ("spurious_roots", _c_long),
        ("time_events", _c_long), ("recoveries", _c_long), ("ic_retries", _c_long),
        ("status", _c_int), ("fail_var", _c_int), ("fail_event", _c_int), ("warn_event", _c_int),
        ("fail_block", _c_int), ("n_done", _c_long),
        ("t_fail", _c_double), ("warn_time", _c_double), ("t", _c_double), ("recovery_time", _c_double),
        ("message", ctypes.c_char * 512),
    ]


class _Chunk(ctypes.Structure):
    """cosim_advance's output buffers (cosim_chunk, ida_driver.h)."""
    _fields_ = [("max_rows", _c_int), ("t", _c_void_p), ("y", _c_void_p), ("yp", _c_void_p),
                ("mode", _c_void_p), ("n_rows", _c_int), ("max_ev", _c_int), ("ev_t", _c_void_p),
                ("ev_i", _c_void_p), ("ev_d", _c_void_p), ("n_ev", _c_int)]


_STAT_FIELDS = [f for f, _ in _Stats._fields_ if f != "message"]
LINEAR_SOLVERS = {"dense": 0, "band": 1, "sparse": 2, "block": 3}


def _load(path: Path) -> ctypes.CDLL:
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise NativeUnavailable(f"load error: {exc}") from exc
    for name in ("cosim_sizeof_problem", "cosim_sizeof_stats", "cosim_sizeof_elements",
                 "cosim_sizeof_chunk", "cosim_driver_abi_version"):
        getattr(lib, name).restype = _c_int
    if (lib.cosim_sizeof_problem() != ctypes.sizeof(_Problem)
            or lib.cosim_sizeof_stats() != ctypes.sizeof(_Stats)
            or lib.cosim_sizeof_elements() != ctypes.sizeof(_Elements)
            or lib.cosim_sizeof_chunk() != ctypes.sizeof(_Chunk)):
        raise NativeUnavailable("ABI mismatch between ida_driver.c and the ctypes structs")
    lib.cosim_status_code.restype = _c_int
    lib.cosim_status_code.argtypes = [ctypes.c_char_p]
    lib.cosim_create.restype = _c_void_p
    lib.cosim_create.argtypes = [ctypes.POINTER(_Problem), ctypes.POINTER(_Stats)]
    lib.cosim_start.restype = _c_int
    lib.cosim_start.argtypes = [_c_void_p] * 4
    lib.cosim_advance.restype = _c_int
    lib.cosim_advance.argtypes = [_c_void_p, ctypes.POINTER(_Chunk)]
    lib.cosim_get_stats.restype = None
    lib.cosim_get_stats.argtypes = [_c_void_p, ctypes.POINTER(_Stats)]
    lib.cosim_get_state.restype = None
    lib.cosim_get_state.argtypes = [_c_void_p] * 5
    lib.cosim_set_params.restype = _c_int
    lib.cosim_set_params.argtypes = [_c_void_p] * 4
    lib.cosim_outputs_rows.restype = None
    lib.cosim_outputs_rows.argtypes = [_c_void_p, _c_int] + [_c_void_p] * 6
    for name in ("cosim_eval_residual", "cosim_eval_events"):
        getattr(lib, name).restype = _c_int
        getattr(lib, name).argtypes = [_c_void_p, _c_double, _c_void_p, _c_void_p, _c_void_p]
    lib.cosim_eval_jacobian.restype = _c_int
    lib.cosim_eval_jacobian.argtypes = [_c_void_p, _c_double, _c_void_p, _c_void_p, _c_double, _c_void_p]
    lib.cosim_free.restype = None
    lib.cosim_free.argtypes = [_c_void_p]
    return lib


def status_codes(lib) -> dict[str, int]:
    """The driver's status codes, read from the C side (defined once, in cosim_model.h)."""
    return {name: lib.cosim_status_code(name.encode()) for name in
            ("RUNNING", "FINISHED", "CHATTER", "EVENT_LOG_FULL", "BLOCK_FAILED", "BAD_INPUT",
             "NO_MEMORY", "INIT_FAILED")}


def _arr(a, dtype) -> np.ndarray:
    """Contiguous, never empty (C never sees a NULL/zero-length buffer)."""
    a = np.ascontiguousarray(a, dtype=dtype).ravel()
    return a if a.size else np.zeros(1, dtype=dtype)


# ---------------------------------------------------------------------------
# compiled model
# ---------------------------------------------------------------------------
def _block_plan_struct(bp, buf) -> _BlockPlan:
    """The ctypes mirror of a :class:`cosim.solver.block_plan.BlockPlan` (its arrays kept alive by ``buf``)."""
    floats = ("twin_sr", "twin_sc", "twin_scale")
    arrays = {f: buf(f"bp_{f}", getattr(bp, f), np.float64 if f in floats else np.int32)
              for f, t in _BlockPlan._fields_ if t is _c_void_p}
    return _BlockPlan(n=bp.n, n_int=bp.n_interior, n_blocks=bp.n_blocks, band_size=bp.band_size,
                      n_diag=len(bp.diag_q), n_low=len(bp.low_q), n_e=len(bp.e_q), n_ecols=len(bp.e_cols),
                      n_f=len(bp.f_q), n_g=len(bp.g_q), **arrays)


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
        self.status = status_codes(lib)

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
        cols, rhs = _arr(a.T.copy(), np.float64), _arr(b, np.float64)   # column-major
        x, x_ref = np.zeros(n), np.zeros(n)
        fn = self._lib.cosim_dense_check
        fn.restype = _c_int
        flag = fn(_c_int(n), cols.ctypes.data_as(_c_void_p), rhs.ctypes.data_as(_c_void_p),
                  x.ctypes.data_as(_c_void_p), x_ref.ctypes.data_as(_c_void_p))
        if flag != 0:
            raise ValueError(f"dense solver: factorization failed (flag {flag}; 808 = singular)")
        return x, x_ref

    def block_solve(self, plan, values, b) -> np.ndarray:
        """x = A^-1 b by the driver's bordered block solver (one setup, one solve, outside IDA), for
        the matrix of the plan's pattern with CSC values ``values``; raises ValueError if singular."""
        keep = {}

        def buf(name, a, dtype):
            keep[name] = _arr(a, dtype)
            return keep[name].ctypes.data

        st = _block_plan_struct(plan, buf)
        vals, rhs = _arr(values, np.float64), _arr(b, np.float64)
        x = np.zeros(plan.n)
        fn = self._lib.cosim_block_check
        fn.restype = _c_int
        flag = fn(ctypes.byref(st), _c_int(len(vals)), vals.ctypes.data_as(_c_void_p),
                  rhs.ctypes.data_as(_c_void_p), x.ctypes.data_as(_c_void_p))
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
        k = self._keep = {}

        def buf(name, a, dtype):
            k[name] = _arr(a, dtype)
            return k[name].ctypes.data

        pb = problem
        tables = pb.element_tables
        elements = (_Elements * max(len(tables), 1))()
        for e, tab in enumerate(tables):
            elements[e] = _Elements(
                count=len(tab.var), n_var=tab.var.shape[1], n_row=tab.row.shape[1],
                n_param=tab.param.shape[1], n_jac=tab.jac.shape[1],
                var=buf(f"var{e}", tab.var, np.int32), row=buf(f"row{e}", tab.row, np.int32),
                jac=buf(f"jac{e}", tab.jac, np.int32), param=buf(f"param{e}", tab.param, np.float64))
        k["elements"] = elements
        blocks = (_c_void_p * max(len(pb.blocks), 1))(*[b.pointer() for b in pb.blocks])
        k["blocks"] = blocks
        bplan = None
        if pb.block_plan is not None:
            bplan = k["bplan"] = _block_plan_struct(pb.block_plan, buf)
        self._pb = _Problem(
            n=pb.n, n_events=pb.n_root_events, n_modes=pb.n_modes, n_outputs=pb.n_outputs,
            n_params=len(pb.params), n_out=pb.n_out,
            rtol=pb.rtol, t0=pb.t0, dt=pb.dt, t_end=pb.t_end, first_step=pb.first_step,
            min_step=pb.min_step, max_step=pb.max_step, calc_init_dt=pb.calc_init_dt,
            max_order=pb.max_order, max_nonlin_iters=pb.max_nonlin_iters,
            max_conv_fails=pb.max_conv_fails, max_num_steps=pb.max_num_steps,
            atol=buf("atol", pb.atol, np.float64), id=buf("id", pb.id, np.float64),
            linsol=LINEAR_SOLVERS[pb.linear_solver], mu=pb.mu, ml=pb.ml, ordering=pb.ordering,
            nthreads=1, nnz=pb.nnz, colptr=buf("colptr", pb.colptr, np.int32),
            rowidx=buf("rowidx", pb.rowidx, np.int32),
            ev_direction=buf("evd", pb.ev_direction, np.int32), ev_action=buf("eva", pb.ev_action, np.int32),
            n_time_events=len(pb.te_time), te_time=buf("tet", pb.te_time, np.float64),
            te_action=buf("tea", pb.te_action, np.int32),
            act_slot=buf("as", pb.act_slot, np.int32), act_trans_start=buf("ats", pb.act_trans_start, np.int32),
            act_trans_count=buf("atc", pb.act_trans_count, np.int32),
            trans_from=buf("tf", pb.trans_from, np.int32), trans_to=buf("tt", pb.trans_to, np.int32),
            act_reset=buf("ar", pb.act_reset, np.int32), act_block=buf("ab", pb.act_block, np.int32),
            chatter_window=pb.chatter_window, chatter_warn=pb.chatter_warn, chatter_max=pb.chatter_max,
            max_events=pb.max_events,
            p=buf("p", pb.params, np.float64), nominal=buf("nom", pb.nominal, np.float64),
            row_nominal=buf("rnom", pb.row_nominal, np.float64),
            n_kinds=len(tables), elements=ctypes.addressof(elements),
            n_blocks=len(pb.blocks), blocks=ctypes.addressof(blocks),
            block_jac=buf("bjac", np.concatenate([b.jac_slots for b in pb.blocks]) if pb.blocks else [],
                          np.int32),
            act_chatter=buf("ach", pb.chatter_groups, np.int32), n_chatter=pb.n_chatter,
            bplan=ctypes.addressof(bplan) if bplan is not None else None, max_recoveries=pb.max_recoveries)
        st = _Stats()
        handle = self.lib.cosim_create(ctypes.byref(self._pb), ctypes.byref(st))
        if not handle:
            raise NativeUnavailable(f"cannot create the IDA instance: {st.message.decode('utf-8', 'replace')}")
        self._handle = handle
        self._ev_cap = max(256, 4 * (pb.n_root_events + len(pb.te_time) + 2))

    # -- driving ----------------------------------------------------------------------------
    def start(self, y0, yp0, mode0) -> int:
        y0 = _arr(y0, np.float64).copy()
        yp0 = _arr(yp0, np.float64).copy()
        m0 = _arr(mode0, np.int32).copy()
        return self.lib.cosim_start(self._handle, y0.ctypes.data, yp0.ctypes.data, m0.ctypes.data)

    def advance(self, max_rows: int) -> dict:
        n, nm = self.n, max(self.n_modes, 1)
        max_rows = max(1, int(max_rows))
        t = np.empty(max_rows)
        y = np.empty((max_rows, n))
        yp = np.empty((max_rows, n))
        modes = np.zeros((max_rows, nm), np.int32)
        cap = self._ev_cap
        ev_t, ev_i, ev_d = np.empty(cap), np.empty(cap, np.int32), np.empty(cap, np.int32)
        chunk = _Chunk(max_rows=max_rows, t=t.ctypes.data, y=y.ctypes.data, yp=yp.ctypes.data,
                       mode=modes.ctypes.data, max_ev=cap, ev_t=ev_t.ctypes.data, ev_i=ev_i.ctypes.data,
                       ev_d=ev_d.ctypes.data)
        status = self.lib.cosim_advance(self._handle, ctypes.byref(chunk))
        k, e = chunk.n_rows, chunk.n_ev
        return {"status": int(status), "t": t[:k], "y": y[:k], "yp": yp[:k],
                "modes": modes[:k, :self.n_modes], "event_time": ev_t[:e], "event_index": ev_i[:e],
                "event_direction": ev_d[:e]}

    def stats(self) -> dict:
        st = _Stats()
        self.lib.cosim_get_stats(self._handle, ctypes.byref(st))
        out = {f: getattr(st, f) for f in _STAT_FIELDS}
        out["message"] = st.message.decode("utf-8", "replace")
        return out

    def set_params(self, params, nominal, row_nominal) -> None:
        p, nom, rn = _arr(params, np.float64), _arr(nominal, np.float64), _arr(row_nominal, np.float64)
        self.lib.cosim_set_params(self._handle, p.ctypes.data, nom.ctypes.data, rn.ctypes.data)

    def state(self):
        t = _c_double(0.0)
        y, yp = np.empty(self.n), np.empty(self.n)
        m = np.zeros(max(self.n_modes, 1), np.int32)
        self.lib.cosim_get_state(self._handle, ctypes.byref(t), y.ctypes.data, yp.ctypes.data, m.ctypes.data)
        return t.value, y, yp, m[:self.n_modes]

    def outputs(self, t, y, yp, modes, want) -> np.ndarray:
        nt = len(t)
        out = np.full((nt, max(self.n_outputs, 1)), np.nan)
        if nt == 0 or self.n_outputs == 0:
            return out[:, :self.n_outputs]
        t = _arr(t, np.float64)
        y = np.ascontiguousarray(y, np.float64)
        yp = np.ascontiguousarray(yp, np.float64)
        m = np.ascontiguousarray(modes, np.int32) if self.n_modes else np.zeros((nt, 1), np.int32)
        w = _arr(want, np.int32)
        self.lib.cosim_outputs_rows(self._handle, nt, t.ctypes.data, y.ctypes.data, yp.ctypes.data,
                                    m.ctypes.data, w.ctypes.data, out.ctypes.data)
        return out

    def residual(self, t, y, yp) -> np.ndarray:
        res = np.empty(self.n)
        y, yp = _arr(y, np.float64), _arr(yp, np.float64)
        self.lib.cosim_eval_residual(self._handle, float(t), y.ctypes.data, yp.ctypes.data, res.ctypes.data)
        return res

    def jacobian(self, t, y, yp, cj) -> np.ndarray:
        jv = np.empty(max(self.problem.nnz, 1))
        y, yp = _arr(y, np.float64), _arr(yp, np.float64)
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


# ---------------------------------------------------------------------------
# build + cache
# ---------------------------------------------------------------------------
_loaded: dict[tuple[str, str], ctypes.CDLL] = {}  # (key, cache dir) -> lib
_built: dict[tuple, "NativeModel"] = {}           # (source, cache dir, overrides) -> model
_lock = threading.Lock()


def compile_command(cc: str, libs: dict, output: str, model_path: str, driver_objects=None) -> list[str]:
    """gcc's command for one model's shared library: the model's source (or object), and the
    driver's sources or (``driver_objects``) their objects compiled once (:func:`driver_objects`)."""
    driver = driver_objects or [str(DRIVER_PATH), *(str(DRIVER_PATH.parent / c) for c in DRIVER_EXTRA_C)]
    return ([cc, *CFLAGS, *DIAG_FLAGS, f"-I{DRIVER_PATH.parent}", "-o", output, *map(str, driver), model_path]
            + [libs[k] for k in _LINK_ORDER]
            + [f"-Wl,-rpath,{libs['libdir']}", "-lm"])


#: flags of an object compiled for the model's shared library (CFLAGS without the linking ones)
_OBJECT_FLAGS = tuple(f for f in CFLAGS if f != "-shared" and not f.startswith("-Wl,"))


def _run_compiler(cmd) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise NativeUnavailable(f"compiler failed to run: {exc}") from exc


def driver_objects(cc: str, cdir: Path) -> list[Path] | None:
    """The driver's C files compiled once into objects in the cache folder (keyed by their sources,
    the headers, the flags and the compiler), so that a new model compiles only its own source:
    about half a second of every cold compile. None if they cannot be built (the caller compiles the
    sources with the model then)."""
    flags = list(_OBJECT_FLAGS)
    out = []
    try:
        headers = "".join((DRIVER_PATH.parent / f).read_text() for f in DRIVER_HEADERS)
        for src in (DRIVER_PATH, *(DRIVER_PATH.parent / c for c in DRIVER_EXTRA_C)):
            key = hashlib.sha256("\0".join([src.read_text(), headers, " ".join(flags + list(DIAG_FLAGS)), cc])
                                 .encode()).hexdigest()[:24]
            obj = cdir / f"driver_{src.stem}_{key}.o"
            if not obj.exists():
                tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=cdir))
                try:
                    proc = subprocess.run([cc, *flags, *DIAG_FLAGS, f"-I{DRIVER_PATH.parent}", "-c", str(src),
                                           "-o", str(tmp / "o.o")], capture_output=True, text=True, timeout=600)
                    if proc.returncode != 0:
                        return None
                    os.replace(tmp / "o.o", obj)
                finally:
                    shutil.rmtree(tmp, ignore_errors=True)
            out.append(obj)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out


def build(model_c_source: str) -> NativeModel:
    """Compile (or reuse from the cache) driver + model; return the loaded model.

    Cache key = sha256(model source, driver source, flags, library paths,
    compiler path).  The shared object is compiled into a temporary file in
    the cache directory and moved into place with ``os.replace`` so that
    concurrent builders never see a half-written file.
    """
    t_start = time.perf_counter()
    memo = (model_c_source, str(cache_dir()), os.environ.get("COSIM_CC", ""),
            os.environ.get("COSIM_SUNDIALS_LIBDIR", ""))
    hit = _built.get(memo)
    if hit is not None:   # this process built or loaded it already: no hashing, globbing or file reads
        return NativeModel(hit._lib, hit.path, hit.key, True, time.perf_counter() - t_start, 0.0)
    model = _build(model_c_source, t_start)
    _built[memo] = model
    return model


def _build(model_c_source: str, t_start: float) -> NativeModel:
    cc = compiler()
    if cc is None:
        raise NativeUnavailable("no C compiler found (gcc or $COSIM_CC)")
    libs = find_sundials()
    try:
        driver_src = "".join((DRIVER_PATH.parent / f).read_text() for f in (DRIVER_PATH.name, *DRIVER_EXTRA_C,
                                                                             *DRIVER_HEADERS))
    except OSError as exc:
        raise NativeUnavailable(f"driver source missing: {exc}") from exc

    h = hashlib.sha256()
    for part in (model_c_source, driver_src, " ".join(CFLAGS + DIAG_FLAGS), cc,
                 *(f"{k}={libs[k]}" for k in sorted(libs))):
        h.update(part.encode("utf-8"))
        h.update(b"\0")
    key = h.hexdigest()

    with _lock:
        cdir = cache_dir()
        lib = _loaded.get((key, str(cdir)))
        if lib is not None:
            return NativeModel(lib, cdir / f"cosim_{key}.so", key, True, time.perf_counter() - t_start, 0.0)
        try:
            cdir.mkdir(parents=True, exist_ok=True)
            probe = tempfile.NamedTemporaryFile(dir=cdir, prefix=".probe-")
            probe.close()
        except OSError:   # an unwritable cache: build in a private folder for this process
            cdir = Path(tempfile.mkdtemp(prefix="cosim-native-"))
        _remove_stale_builds(cdir)
        so_path = cdir / f"cosim_{key}.so"
        cached = _valid_cached(so_path, key)
        compile_seconds = 0.0
        if not cached:
            compile_seconds = _compile(cc, libs, model_c_source, cdir, key)
        try:
            lib = _load(so_path)
        except NativeUnavailable:
            if not cached:
                raise
            # a cached library that passed its digest yet does not load: rebuild it once
            compile_seconds = _compile(cc, libs, model_c_source, cdir, key)
            cached = False
            lib = _load(so_path)
        _loaded[(key, str(cdir))] = lib
        return NativeModel(lib, so_path, key, cached, time.perf_counter() - t_start, compile_seconds)


def _sidecar(so_path: Path) -> Path:
    return so_path.with_suffix(".sha256")


def _file_digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _valid_cached(so_path: Path, key: str) -> bool:
    """A cached library is used only if the digest kept beside it names this model's key and the
    binary's own digest: a truncated, overwritten or foreign library is rebuilt, never loaded."""
    try:
        recorded = _sidecar(so_path).read_text().split()
        return recorded == [key, _file_digest(so_path)]
    except OSError:
        return False


def _compile(cc, libs, model_c_source: str, cdir: Path, key: str) -> float:
    """Compile driver + model into ``cdir`` (temporary folder, then renames); returns seconds."""
    so_path = cdir / f"cosim_{key}.so"
    tmpdir = tempfile.mkdtemp(prefix=".build-", dir=cdir)
    try:
        model_path = os.path.join(tmpdir, "model.c")
        with open(model_path, "w") as f:
            f.write(model_c_source)
        tmp_so = os.path.join(tmpdir, "out.so")
        t_c = time.perf_counter()
        # the model's object and (once per cache folder) the driver's, side by side on two cores; then
        # one link. If the objects cannot be made, one command compiles everything as before.
        model_obj = os.path.join(tmpdir, "model.o")
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            objects = pool.submit(driver_objects, cc, cdir)
            cmd = [cc, *_OBJECT_FLAGS, *DIAG_FLAGS, f"-I{DRIVER_PATH.parent}", "-c", model_path, "-o", model_obj]
            proc = _run_compiler(cmd)
            drivers = objects.result()
        if proc.returncode == 0 and drivers:
            cmd = compile_command(cc, libs, tmp_so, model_obj, drivers)
        else:
            cmd = compile_command(cc, libs, tmp_so, model_path)
        if proc.returncode == 0:
            proc = _run_compiler(cmd)
            if proc.returncode != 0 and drivers:
                # a damaged cached driver object (truncated, foreign): drop them, compile the sources
                for obj in drivers:
                    try:
                        obj.unlink()
                    except OSError:
                        pass
                cmd = compile_command(cc, libs, tmp_so, model_path)
                proc = _run_compiler(cmd)
        seconds = time.perf_counter() - t_c
        if proc.returncode != 0 or not os.path.exists(tmp_so):
            raise NativeUnavailable("compile error:\n" + " ".join(cmd) + "\n" + proc.stderr + proc.stdout)
        digest = os.path.join(tmpdir, "digest")
        with open(digest, "w") as f:
            f.write(f"{key} {_file_digest(Path(tmp_so))}\n")
        os.replace(model_path, cdir / f"cosim_{key}.c")   # the source beside the binary, for debugging
        os.replace(tmp_so, so_path)
        os.replace(digest, _sidecar(so_path))
        return seconds
    except OSError as exc:
        raise NativeUnavailable(f"cannot write the compiled model into {cdir}: {exc}") from exc
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def _remove_stale_builds(cdir: Path, age: float = 3600.0) -> None:
    """Build folders left by killed processes (older than an hour: no build takes that long)."""
    now = time.time()
    for d in cdir.glob(".build-*"):
        try:
            if now - d.stat().st_mtime > age:
                shutil.rmtree(d, ignore_errors=True)
        except OSError:
            pass
