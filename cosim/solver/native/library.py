"""The ctypes front of the native driver: mirrors of its C structs, the prototypes of its entry points,
and the conversions of a problem's arrays into the structs.

The structs must match ``ida_driver.c`` and ``cosim_model.h`` field for field; :func:`load` checks
their sizes against the library's own and refuses a mismatch. The one call of ``cosim_advance``
is :func:`advance`.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from cosim.solver.abi import STATUS

class NativeUnavailable(Exception):
    """The native path cannot be used (no compiler, no SUNDIALS libraries,
    compile error, load error).  ``reason`` holds the explanation."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason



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
        ("nonlin_conv_coef", _c_double), ("newton_rate_floor", _c_double),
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


class Stats(ctypes.Structure):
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


STAT_FIELDS = [f for f, _ in Stats._fields_ if f != "message"]
LINEAR_SOLVERS = {"dense": 0, "band": 1, "sparse": 2, "block": 3}


def load(path: Path) -> ctypes.CDLL:
    """The driver+model library at ``path`` with its prototypes declared; NativeUnavailable if it does
    not load or its structs are not those mirrored here."""
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise NativeUnavailable(f"load error: {exc}") from exc
    for name in ("cosim_sizeof_problem", "cosim_sizeof_stats", "cosim_sizeof_elements",
                 "cosim_sizeof_chunk", "cosim_driver_abi_version"):
        getattr(lib, name).restype = _c_int
    if (lib.cosim_sizeof_problem() != ctypes.sizeof(_Problem)
            or lib.cosim_sizeof_stats() != ctypes.sizeof(Stats)
            or lib.cosim_sizeof_elements() != ctypes.sizeof(_Elements)
            or lib.cosim_sizeof_chunk() != ctypes.sizeof(_Chunk)):
        raise NativeUnavailable("ABI mismatch between ida_driver.c and the ctypes structs")
    lib.cosim_status_code.restype = _c_int
    lib.cosim_status_code.argtypes = [ctypes.c_char_p]
    lib.cosim_create.restype = _c_void_p
    lib.cosim_create.argtypes = [ctypes.POINTER(_Problem), ctypes.POINTER(Stats)]
    lib.cosim_start.restype = _c_int
    lib.cosim_start.argtypes = [_c_void_p] * 4
    _declare_advance(lib)
    lib.cosim_get_stats.restype = None
    lib.cosim_get_stats.argtypes = [_c_void_p, ctypes.POINTER(Stats)]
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
    """The driver's status codes, read from the C side (defined once, in cosim_model.h; the names
    are those of :data:`cosim.solver.abi.STATUS`)."""
    return {name: lib.cosim_status_code(name.encode()) for name in STATUS}


# -- cosim_advance: its prototype and its one call --------------------------------------------------

class _Chunk(ctypes.Structure):
    """cosim_advance's output buffers (cosim_chunk, ida_driver.h)."""
    _fields_ = [("max_rows", _c_int), ("t", _c_void_p), ("y", _c_void_p), ("yp", _c_void_p),
                ("mode", _c_void_p), ("n_rows", _c_int), ("max_ev", _c_int), ("ev_t", _c_void_p),
                ("ev_i", _c_void_p), ("ev_d", _c_void_p), ("n_ev", _c_int)]


def _declare_advance(lib) -> None:
    lib.cosim_advance.restype = _c_int
    lib.cosim_advance.argtypes = [_c_void_p, ctypes.POINTER(_Chunk)]


def advance(lib, handle, max_rows: int, n: int, n_modes: int, ev_cap: int) -> dict:
    """One call of ``cosim_advance``: up to ``max_rows`` output rows (n unknowns, n_modes mode slots)
    and ``ev_cap`` event-log entries, as a session's chunk."""
    nm = max(n_modes, 1)
    t = np.empty(max_rows)
    y = np.empty((max_rows, n))
    yp = np.empty((max_rows, n))
    modes = np.zeros((max_rows, nm), np.int32)
    ev_t, ev_i, ev_d = np.empty(ev_cap), np.empty(ev_cap, np.int32), np.empty(ev_cap, np.int32)
    chunk = _Chunk(max_rows=max_rows, t=t.ctypes.data, y=y.ctypes.data, yp=yp.ctypes.data, mode=modes.ctypes.data,
                   max_ev=ev_cap, ev_t=ev_t.ctypes.data, ev_i=ev_i.ctypes.data, ev_d=ev_d.ctypes.data)
    status = lib.cosim_advance(handle, ctypes.byref(chunk))
    k, e = chunk.n_rows, chunk.n_ev
    return {"status": int(status), "t": t[:k], "y": y[:k], "yp": yp[:k], "modes": modes[:k, :n_modes],
            "event_time": ev_t[:e], "event_index": ev_i[:e], "event_direction": ev_d[:e]}


def arr(a, dtype) -> np.ndarray:
    """Contiguous, never empty (C never sees a NULL/zero-length buffer)."""
    a = np.ascontiguousarray(a, dtype=dtype).ravel()
    return a if a.size else np.zeros(1, dtype=dtype)


def block_plan_struct(bp, buf) -> _BlockPlan:
    """The ctypes mirror of a :class:`cosim.solver.block_plan.BlockPlan` (its arrays kept alive by ``buf``)."""
    floats = ("twin_sr", "twin_sc", "twin_scale")
    arrays = {f: buf(f"bp_{f}", getattr(bp, f), np.float64 if f in floats else np.int32)
              for f, t in _BlockPlan._fields_ if t is _c_void_p}
    return _BlockPlan(n=bp.n, n_int=bp.n_interior, n_blocks=bp.n_blocks, band_size=bp.band_size,
                      n_diag=len(bp.diag_q), n_low=len(bp.low_q), n_e=len(bp.e_q), n_ecols=len(bp.e_cols),
                      n_f=len(bp.f_q), n_g=len(bp.g_q), **arrays)



def problem_struct(pb, keep: dict) -> _Problem:
    """The cosim_problem of a :class:`cosim.solver.problem.Problem`; every array it points to is
    kept alive in ``keep`` (the session's)."""
    def buf(name, a, dtype):
        keep[name] = arr(a, dtype)
        return keep[name].ctypes.data

    tables = pb.element_tables
    elements = (_Elements * max(len(tables), 1))()
    for e, tab in enumerate(tables):
        elements[e] = _Elements(
            count=len(tab.var), n_var=tab.var.shape[1], n_row=tab.row.shape[1],
            n_param=tab.param.shape[1], n_jac=tab.jac.shape[1],
            var=buf(f"var{e}", tab.var, np.int32), row=buf(f"row{e}", tab.row, np.int32),
            jac=buf(f"jac{e}", tab.jac, np.int32), param=buf(f"param{e}", tab.param, np.float64))
    keep["elements"] = elements
    blocks = (_c_void_p * max(len(pb.blocks), 1))(*[b.pointer() for b in pb.blocks])
    keep["blocks"] = blocks
    bplan = None
    if pb.block_plan is not None:
        bplan = keep["bplan"] = block_plan_struct(pb.block_plan, buf)
    return _Problem(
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
        bplan=ctypes.addressof(bplan) if bplan is not None else None, max_recoveries=pb.max_recoveries,
        nonlin_conv_coef=pb.nonlin_conv_coef, newton_rate_floor=pb.newton_rate_floor)
