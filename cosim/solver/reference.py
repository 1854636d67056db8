"""The reference backend: scikit-sundae's IDA with the generated Python model.

The only module that imports sksundae. :class:`ReferenceSession` offers the native session's
interface (start / advance in chunks / stats / outputs / close) and makes exactly the calls of
the compiled driver (``cosim/solver/native/ida_driver.c``): ``IDASetStopTime(min(next time event,
t_end))``, ``IDASolve(t_k, IDA_NORMAL)``, ``IDAClearStopTime``; at a root or a scheduled time
the actions of the event table (:mod:`cosim.solver.problem`) -- mode transitions, resets, block
updates -- followed by IDAReInit + IDACalcIC when anything changed (always at a scheduled
time). Same calls, same residual bits, same steps.
"""

from __future__ import annotations

import ctypes
import math
import warnings
from pathlib import Path

import numpy as np
from sksundae.ida import IDA

from cosim.compiler import codegen
from cosim.solver.blocks import BlockError


_ROOT_RETURN = 2
_TSTOP_RETURN = 1
_ERR_FAIL, _CONV_FAIL = -3, -4   # IDA: error test / corrector failed repeatedly (a recovery restart may follow)
# status codes and IC step scales: one source, cosim_model.h (read by cosim.solver.abi)
from cosim.solver.abi import (BLOCK_FAILED, CHATTER, EVENT_LOG_FULL, FINISHED, IC_STEP_SCALES,  # noqa: E402
                              INIT_FAILED, RUNNING)


def too_close(t_next: float, t_now: float) -> bool:
    """True if IDA would refuse t_next as too close to t_now (IDASolve's first-call test)."""
    gap = abs(t_next - t_now)
    return gap == 0.0 or gap < 2.0 * np.finfo(float).eps * (abs(t_now) + abs(t_next))


class ReferenceSession:
    """One scikit-sundae IDA instance, driven like the native handle."""

    _STAT_NAMES = ("steps", "res_evals", "jac_evals", "lin_res_evals", "nonlin_iters", "nonlin_conv_fails",
                   "err_test_fails", "root_evals")

    def __init__(self, system, problem):
        self.system, self.pb = system, problem
        pb = problem
        # the bordered block solver is the native driver's; here the same (exact) Newton systems are
        # solved by a band LU of the same pattern
        self._solver = "band" if pb.linear_solver == "block" else pb.linear_solver
        self.n, self.n_modes, self.n_outputs = pb.n, pb.n_modes, pb.n_outputs
        hooks = {}
        if pb.blocks:
            from cosim.solver.blocks import PythonHooks
            hooks = PythonHooks(pb).hooks()
        self.fns = codegen.bind_python(system.python_source(), params=pb.params, nominal=pb.nominal,
                                       row_nominal=pb.row_nominal, colptr=pb.colptr, rowidx=pb.rowidx,
                                       element_tables=pb.element_tables, linear_solver=self._solver, **hooks)
        self.modes = [0] * pb.n_modes   # the userdata: mutated in place at events
        ev = self.fns["events"]
        n_ev = pb.n_root_events
        if n_ev:
            ev.direction = [int(d) for d in pb.ev_direction]
            ev.terminal = [True] * n_ev
        options = dict(
            userdata=self.modes, calc_initcond="yp0", calc_init_dt=pb.calc_init_dt,
            algebraic_idx=[i for i in range(pb.n) if pb.id[i] == 0.0] or None, first_step=pb.first_step,
            min_step=pb.min_step, max_step=pb.max_step, rtol=pb.rtol, atol=np.asarray(pb.atol),
            linsolver=self._solver, max_order=pb.max_order, max_num_steps=pb.max_num_steps,
            max_nonlin_iters=pb.max_nonlin_iters, max_conv_fails=pb.max_conv_fails,
            jacfn=self.fns["jacobian"])
        if self._solver == "band":
            options.update(lband=pb.ml, uband=pb.mu)
        elif self._solver == "sparse":
            from scipy import sparse
            options.update(sparsity=sparse.csc_matrix(
                (np.ones(pb.nnz), pb.rowidx, pb.colptr), shape=(pb.n, pb.n)))
        if n_ev:
            options.update(eventsfn=ev, num_events=n_ev)
        self._options = options
        self._ic_solvers = {}             # IC step scale -> an IDA of that calc_init_dt (consistent_ic)
        self.solver = self._ida(1.0)
        self.probe = None
        self.counters: dict = {}
        self.finished = False

    # -- the event table, as the C driver interprets it -----------------------------------------
    def _reset_stats(self):
        self.counters = {name: 0 for name in self._STAT_NAMES}
        self.counters.update(reinits=0, n_events=0, spurious_roots=0, time_events=0, recoveries=0, ic_retries=0,
                             recovery_time=float("nan"), status=0, fail_var=-1,
                             fail_event=-1, warn_event=-1, fail_block=-1, t_fail=float("nan"),
                             warn_time=float("nan"), message="")
        cap = max(self.pb.chatter_max, self.pb.chatter_warn) + 1
        self._chat = [[] for _ in range(self.pb.n_chatter)]
        self._chat_cap = max(cap, 1)

    def _chatter(self, slot, ev, t) -> bool:
        ring = self._chat[slot]
        ring.append(t)
        if len(ring) > self._chat_cap:
            del ring[0]
        cnt = sum(1 for x in ring if t - x <= self.pb.chatter_window)
        c = self.counters
        if self.pb.chatter_warn > 0 and cnt > self.pb.chatter_warn and c["warn_event"] < 0:
            c["warn_event"], c["warn_time"] = ev, t
        if self.pb.chatter_max > 0 and cnt > self.pb.chatter_max:
            c["message"] = (f"chattering: chatter group {slot} fired {cnt} times within "
                            f"{self.pb.chatter_window:g} s (event {ev}, t={t!r})")
            c["fail_event"] = ev
            return True
        return False

    def _apply(self, ev: int, action: int, t: float, y: np.ndarray, yp: np.ndarray):
        """(changed, stop) for event ``ev`` with its ``action``; changed is None for a spurious root."""
        pb = self.pb
        slot, changed, stop = int(pb.act_slot[action]), False, 0
        if slot >= 0:
            a, k = int(pb.act_trans_start[action]), int(pb.act_trans_count[action])
            target = next((int(pb.trans_to[j]) for j in range(a, a + k) if pb.trans_from[j] == self.modes[slot]), None)
            if target is None:
                return None, 0
            self.modes[slot] = target
            changed = True
        if pb.act_reset[action] >= 0:
            self.fns["reset"](int(pb.act_reset[action]), t, y, yp, self.modes)
            changed = True
        if pb.act_block[action] >= 0:
            from cosim.solver.blocks import event_update
            ok, bchanged = event_update(pb, int(pb.act_block[action]), t, y, yp)
            if not ok:
                self.counters["fail_block"] = int(pb.act_block[action])
                b = int(pb.act_block[action])
                self.counters["message"] = f"external block {b}: event update failed: {pb.blocks[b].error}"
                return changed, BLOCK_FAILED
            changed = changed or bchanged
        if self.counters["n_events"] >= pb.max_events:
            self.counters["message"] = f"event log full (max_events={pb.max_events}) at t={t!r} (event {ev})"
            self.counters["fail_event"] = ev
            return changed, EVENT_LOG_FULL
        group = int(pb.chatter_groups[action])
        if group >= 0 and self._chatter(group, ev, t):
            stop = CHATTER
        return changed, stop

    def _add_counters(self):
        if self.probe is not None:
            self.probe.add(self.counters)

    def _ida(self, scale: float):
        """The IDA instance whose IDACalcIC takes the fictitious step calc_init_dt x scale (the
        driver's IC_STEP_SCALES; sksundae fixes it per instance, so each scale has its own)."""
        solver = self._ic_solvers.get(scale)
        if solver is None:
            with warnings.catch_warnings():   # sksundae notes that our analytic Jacobian replaces its own
                warnings.filterwarnings("ignore", message="Custom sparse Jacobian approximation")
                solver = IDA(self.fns["residual"], **{**self._options,
                                                      "calc_init_dt": self.pb.calc_init_dt * scale})
            self._ic_solvers[scale] = solver
        return solver

    def _init(self, t, y, yp):
        """A consistent (re)initialisation at t, as the driver's consistent_ic: the default IC step,
        then 100 times longer, then 100 times shorter."""
        r, err = None, None
        for i, scale in enumerate(IC_STEP_SCALES):
            solver = self._ida(scale)
            try:
                r, err = solver.init_step(t, y, yp), None
            except RuntimeError as exc:   # sksundae raises when IDACalcIC fails
                r, err = None, str(exc)
            except BlockError as exc:     # a block failed while evaluated (cosim.solver.blocks.PythonHooks)
                self.counters["fail_block"] = exc.block
                return None, f"external block {exc.block} failed: {exc}"
            if err is None and not r.success:
                err = r.message
            if err is None:
                self.solver = solver
                self.probe = _IdaCounters(solver)
                return r, None
            if i < len(IC_STEP_SCALES) - 1:
                self.counters["ic_retries"] += 1
        return r, err

    def _fail(self, status, t, message, r=None):
        c = self.counters
        c.update(status=status, t_fail=t, message=message or c["message"])
        if r is not None and c["fail_var"] < 0:
            c["fail_var"] = _fastest(r, self.pb)
        self.finished = True
        return status

    # -- the session interface -----------------------------------------------------------------
    def start(self, y0, yp0, mode0) -> int:
        pb = self.pb
        self._reset_stats()
        self.modes[:] = [int(m) for m in np.asarray(mode0).ravel()[:pb.n_modes]]
        self.k, self.te_next, self.finished = 0, 0, False
        self.t_recovered = pb.t0
        y, yp = np.array(y0, dtype=float), np.array(yp0, dtype=float)
        if pb.blocks:
            from cosim.solver.blocks import start
            for b in range(len(pb.blocks)):
                if not start(pb, b, pb.t0, y, yp):
                    self.counters["fail_block"] = b
                    return self._fail(BLOCK_FAILED, pb.t0,
                                      f"external block start failed at t={pb.t0!r}: {pb.blocks[b].error}")
        while self.te_next < len(pb.te_time) and pb.te_time[self.te_next] <= pb.t0:
            self._apply(pb.n_root_events + self.te_next, int(pb.te_action[self.te_next]), pb.t0, y, yp)
            self.te_next += 1
        r, err = self._init(pb.t0, y, yp)
        if err:
            return self._fail(INIT_FAILED, pb.t0, f"consistent initialisation failed at t={pb.t0!r}: {err}", r)
        self.y, self.yp, self.t = r.y, r.yp, pb.t0
        return 0

    def advance(self, max_rows: int) -> dict:
        pb, c = self.pb, self.counters
        rows_t, rows_y, rows_yp, rows_m = [], [], [], []
        ev_t, ev_i, ev_d = [], [], []

        def store(t):
            rows_t.append(t)
            rows_y.append(np.array(self.y))
            rows_yp.append(np.array(self.yp))
            rows_m.append(list(self.modes))

        def out(status):
            k = len(rows_t)
            return {"status": status, "t": np.array(rows_t, dtype=float),
                    "y": np.array(rows_y, dtype=float).reshape(k, self.n),
                    "yp": np.array(rows_yp, dtype=float).reshape(k, self.n),
                    "modes": np.array(rows_m, dtype=np.int32).reshape(k, self.n_modes),
                    "event_time": np.array(ev_t, dtype=float), "event_index": np.array(ev_i, dtype=np.int32),
                    "event_direction": np.array(ev_d, dtype=np.int32)}

        if self.finished:
            return out(c["status"])
        if self.k == 0:
            store(pb.t0)
            self.k = 1
        ev_fn = self.fns["events"]
        while self.k < pb.n_out and len(rows_t) < max_rows:
            tout = pb.output_time(self.k)
            tstop = pb.t_end
            if self.te_next < len(pb.te_time) and pb.te_time[self.te_next] < tstop:
                tstop = float(pb.te_time[self.te_next])
            t_before, due = self.t, []
            if pb.blocks:   # blocks' scheduled events (an FMU's time events), as the driver
                from cosim.solver.blocks import next_time
                due = [next_time(spec, t_before) for spec in pb.blocks]
                for tb in due:
                    if t_before < tb < tstop:
                        tstop = tb
            try:
                r = self.solver.step(tout, method="normal", tstop=tstop)
            except (KeyError, RuntimeError) as exc:  # sksundae has no message for some IDA flags
                self._add_counters()
                return out(self._fail(-99, self.t, f"IDASolve failed ({exc})"))
            except BlockError as exc:                # as the driver on a block's nonzero return
                self._add_counters()
                self.counters["fail_block"] = exc.block
                return out(self._fail(BLOCK_FAILED, self.t, f"external block {exc.block} failed: {exc}"))
            self.t = float(r.t)
            if r.status in (_ERR_FAIL, _CONV_FAIL) and c["recoveries"] < pb.max_recoveries and self.t > self.t_recovered:
                # the driver's recovery restart: consistent re-initialisation at IDA's last step
                t_failed = self.t
                self.t_recovered = self.t
                self._add_counters()
                c["reinits"] += 1
                r2, err = self._init(self.t, np.array(r.y), np.array(r.yp))
                if err and not pb.blocks and t_before < t_failed:
                    # as the driver: no consistent state at the last step, so back to the state IDA last
                    # returned (self.y, self.yp at t_before; nothing stored or applied since)
                    self._add_counters()
                    c["reinits"] += 1
                    r2, err = self._init(t_before, np.array(self.y), np.array(self.yp))
                    if not err:
                        self.t = t_before
                if not err:
                    if c["recoveries"] == 0:
                        c["recovery_time"] = t_failed
                    c["recoveries"] += 1
                    self.y, self.yp = r2.y, r2.yp
                    continue
                self.t = t_failed
            if r.status < 0:
                self._add_counters()
                return out(self._fail(int(r.status), float(r.t), r.message, r))
            self.y, self.yp = r.y, r.yp
            changed, stop, stopped = False, 0, r.status == _ROOT_RETURN
            if r.status == _ROOT_RETURN:
                fired = np.asarray(r.i_events[-1]).tolist()
                _forget_events(ev_fn)
                y = np.array(r.y)
                for i, d in enumerate(fired):
                    if d == 0:
                        continue
                    ch, stop = self._apply(i, int(pb.ev_action[i]), self.t, y, self.yp)
                    if ch is None:
                        c["spurious_roots"] += 1
                        continue
                    if stop == EVENT_LOG_FULL:
                        break
                    changed = changed or ch
                    ev_t.append(self.t), ev_i.append(i), ev_d.append(int(d))
                    c["n_events"] += 1
                    if stop:
                        break
                self.y = y
            elif r.status == _TSTOP_RETURN and self.t == tstop and tstop < pb.t_end:
                stopped = True
                y = np.array(r.y)
                while self.te_next < len(pb.te_time) and pb.te_time[self.te_next] <= self.t and not stop:
                    ev = pb.n_root_events + self.te_next
                    ch, stop = self._apply(ev, int(pb.te_action[self.te_next]), self.t, y, self.yp)
                    self.te_next += 1
                    c["time_events"] += 1
                    if ch is None:
                        c["spurious_roots"] += 1
                        continue
                    if stop == EVENT_LOG_FULL:
                        break
                    ev_t.append(self.t), ev_i.append(ev), ev_d.append(0)
                    c["n_events"] += 1
                off = pb.n_root_events - sum(spec.n_ev for spec in pb.blocks)
                for spec, tb in zip(pb.blocks, due):
                    if stop:
                        break
                    if tb != math.inf and spec.n_ev > 0 and t_before < tb <= self.t:
                        ev = off + spec.n_ev - 1
                        ch, stop = self._apply(ev, int(pb.ev_action[ev]), self.t, y, self.yp)
                        c["time_events"] += 1
                        if ch is not None and stop != EVENT_LOG_FULL and not spec._struct.quiet_next_time:
                            ev_t.append(self.t), ev_i.append(ev), ev_d.append(0)
                            c["n_events"] += 1
                    off += spec.n_ev
                self.y = y
                changed = True
            if stop:
                self._add_counters()
                return out(self._fail(stop, self.t, ""))
            if stopped:
                if changed:
                    self._add_counters()
                    c["reinits"] += 1
                    r2, err = self._init(self.t, self.y, self.yp)
                    if err:
                        return out(self._fail(INIT_FAILED, self.t,
                                              f"consistent initialisation failed at t={self.t!r}: {err}", r2))
                    self.y, self.yp = r2.y, r2.yp
                if too_close(tout, self.t):
                    store(tout)
                    self.k += 1
                continue
            store(tout)
            self.k += 1
        if self.k >= pb.n_out:
            self._add_counters()
            self.probe = None
            self.finished = True
            c["status"] = FINISHED
            return out(FINISHED)
        return out(RUNNING)

    def stats(self) -> dict:
        out = dict(self.counters)
        if self.probe is not None and not self.finished:
            self.probe.add(out)
        return out

    def set_params(self, params, nominal, row_nominal) -> None:
        self.fns.update(_P=[float(x) for x in params], _NOM=[float(x) for x in nominal],
                        _RNOM=[float(x) for x in row_nominal])

    def outputs(self, t, y, yp, modes, want) -> np.ndarray:
        f = self.fns["outputs"]
        want = [int(w) for w in want]
        rows = [f(ti, zi, zpi, [int(m) for m in mi], want) for ti, zi, zpi, mi in zip(t, y, yp, modes)]
        return np.array(rows, dtype=float).reshape(len(t), self.n_outputs)

    def close(self) -> None:
        self.solver = None


class _IdaCounters:
    """IDA's own counters for a scikit-sundae solver, read through its IDA memory pointer.

    scikit-sundae exposes only nfev/njev. Its Cython ``IDA`` object stores ``void *mem`` as
    its first attribute, after the object header and the vtable pointer; the pointer is
    accepted only if the IDA memory it points to starts with the solver's own SUNContext
    (the next attribute) and the unit round-off, so a different layout is detected rather
    than dereferenced blindly. If the check fails, steps are reported as unavailable.
    """

    _NAMES = ("steps", "res_evals", "jac_evals", "lin_res_evals", "nonlin_iters",
              "nonlin_conv_fails", "err_test_fails", "root_evals")
    _GETTERS = ("IDAGetNumSteps", "IDAGetNumResEvals", "IDAGetNumJacEvals", "IDAGetNumLinResEvals",
                "IDAGetNumNonlinSolvIters", "IDAGetNumNonlinSolvConvFails", "IDAGetNumErrTestFails",
                "IDAGetNumGEvals")

    def __init__(self, solver):
        self.mem = None
        try:
            inner = solver._IDA__IDA
            base = id(inner)
            mem = ctypes.c_void_p.from_address(base + 24).value
            ctx = ctypes.c_void_p.from_address(base + 32).value
            if mem and ctx and ctypes.c_void_p.from_address(mem).value == ctx and \
                    ctypes.c_double.from_address(mem + 8).value == np.finfo(float).eps:
                self.lib = ctypes.CDLL(str(_ida_library()))
                self.mem = ctypes.c_void_p(mem)
                self.solver = inner
        except Exception:  # layout or library not as expected: counters unavailable
            self.mem = None

    def add(self, counters: dict) -> None:
        if self.mem is None:
            counters["steps"] = None
            return
        for name, getter in zip(self._NAMES, self._GETTERS):
            value = ctypes.c_long(0)
            if getattr(self.lib, getter)(self.mem, ctypes.byref(value)) == 0:
                counters[name] = (counters.get(name) or 0) + int(value.value)


def _ida_library() -> Path:
    import sksundae
    libs = Path(sksundae.__file__).resolve().parent.parent / "scikit_sundae.libs"
    return next(libs.glob("libsundials_ida-*.so*"))


def _forget_events(ev) -> None:
    """sksundae keeps every root in lists on the events function; we log them ourselves."""
    for name in ("_i", "_t", "_y", "_yp"):
        getattr(ev, name, []).clear()


def _fastest(r, pb) -> int:
    """Index of the variable changing fastest relative to its tolerance (failure diagnosis)."""
    if r is None:
        return -1
    y, yp = np.atleast_1d(r.y), np.atleast_1d(r.yp)
    if y.size == 0:
        return -1
    weight = np.asarray(pb.atol) + pb.rtol * np.abs(y)
    score = np.where(np.isfinite(yp), np.abs(yp) / weight, np.inf)
    return int(np.argmax(score))
