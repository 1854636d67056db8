"""The reference backend: scikit-sundae's IDA with the generated Python model.

The only module that imports sksundae. :class:`ReferenceSession` offers the native session's
interface (start / advance in chunks / stats / outputs / close) and makes exactly the calls of
the compiled driver (``cosim/solver/native/ida_driver.c``): ``IDASetStopTime(min(next time event,
t_end))``, ``IDASolve(t_k, IDA_NORMAL)``, ``IDAClearStopTime``; at a root or a scheduled time
the actions of the event table (:mod:`cosim.solver.problem`) -- mode transitions, resets, block
updates -- followed by IDAReInit + IDACalcIC when anything changed (always at a scheduled
time). Same calls, same residual bits, same steps. The event rules themselves are
:mod:`cosim.solver.events`; this module composes them around the solver.
"""

from __future__ import annotations

import ctypes
import warnings
from pathlib import Path

import numpy as np
import sksundae
from sksundae.ida import IDA

from cosim.compiler import codegen
from cosim.solver import blocks, events
# status codes and IC step scales: one source, cosim_model.h (read by cosim.solver.abi)
from cosim.solver.abi import (BLOCK_FAILED, CHATTER, EVENT_LOG_FULL, FINISHED, IC_STEP_SCALES,  # noqa: F401
                              INIT_FAILED, RUNNING)   # (all a session's codes are named here, as on the native side)
from cosim.solver.blocks import BlockError




class _ModelActions:
    """What an event's action does to the generated Python model and the external blocks
    (:class:`cosim.solver.events.Actions`)."""

    def __init__(self, pb, fns):
        self.pb, self.fns = pb, fns

    def reset(self, index, t, y, yp, modes):
        self.fns["reset"](index, t, y, yp, modes)

    def block_update(self, block, t, y, yp):
        return blocks.event_update(self.pb, block, t, y, yp)

    def block_error(self, block):
        return self.pb.blocks[block].error

    def block_quiet(self, block):
        return bool(self.pb.blocks[block]._struct.quiet_next_time)


class _Chunk:
    """The output rows and the event log of one call of advance."""

    def __init__(self, n: int, n_modes: int):
        self.n, self.n_modes = n, n_modes
        self.t, self.y, self.yp, self.modes = [], [], [], []
        self.log = events.EventLog()

    def __len__(self):
        return len(self.t)

    def store(self, t, y, yp, modes):
        self.t.append(t)
        self.y.append(np.array(y))
        self.yp.append(np.array(yp))
        self.modes.append(list(modes))

    def out(self, status: int) -> dict:
        k, log = len(self.t), self.log
        return {"status": status, "t": np.array(self.t, dtype=float),
                "y": np.array(self.y, dtype=float).reshape(k, self.n),
                "yp": np.array(self.yp, dtype=float).reshape(k, self.n),
                "modes": np.array(self.modes, dtype=np.int32).reshape(k, self.n_modes),
                "event_time": np.array(log.time, dtype=float), "event_index": np.array(log.index, dtype=np.int32),
                "event_direction": np.array(log.direction, dtype=np.int32)}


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
        hooks = blocks.PythonHooks(pb).hooks() if pb.blocks else {}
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
            from scipy import sparse   # deferred: scipy is heavy (sparse systems only)
            options.update(sparsity=sparse.csc_matrix(
                (np.ones(pb.nnz), pb.rowidx, pb.colptr), shape=(pb.n, pb.n)))
        if n_ev:
            options.update(eventsfn=ev, num_events=n_ev)
        self._options = options
        # [solver] newton_rate_floor and nonlin_conv_coef are native-only: scikit-sundae exposes neither
        # IDASetNonlinConvCoef nor the Newton solver's convergence test, so IDA's own test runs here
        # (docs/verification.md, "Robustness")
        self._ic_solvers = {}             # IC step scale -> an IDA of that calc_init_dt (consistent_ic)
        self.solver = self._ida(1.0)
        self.probe = None
        self.counters: dict = {}
        self.finished = False
        self._actions = _ModelActions(pb, self.fns)
        self._block_events = [spec.n_ev for spec in pb.blocks]

    def _reset_stats(self):
        self.counters = {name: 0 for name in self._STAT_NAMES}
        self.counters.update(reinits=0, n_events=0, spurious_roots=0, time_events=0, recoveries=0, ic_retries=0,
                             recovery_time=float("nan"), status=0, fail_var=-1,
                             fail_event=-1, warn_event=-1, fail_block=-1, t_fail=float("nan"),
                             warn_time=float("nan"), message="")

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
        self.events = events.new_state(pb, self.modes, self.counters)
        self.k, self.finished = 0, False
        self.t_recovered = pb.t0
        y, yp = np.array(y0, dtype=float), np.array(yp0, dtype=float)
        for b in range(len(pb.blocks)):
            if not blocks.start(pb, b, pb.t0, y, yp):
                self.counters["fail_block"] = b
                return self._fail(BLOCK_FAILED, pb.t0,
                                  f"external block start failed at t={pb.t0!r}: {pb.blocks[b].error}")
        events.initial_time_events(pb, self.events, y, yp, self._actions)
        r, err = self._init(pb.t0, y, yp)
        if err:
            return self._fail(INIT_FAILED, pb.t0, f"consistent initialisation failed at t={pb.t0!r}: {err}", r)
        self.y, self.yp, self.t = r.y, r.yp, pb.t0
        return 0

    def advance(self, max_rows: int) -> dict:
        pb = self.pb
        chunk = _Chunk(self.n, self.n_modes)
        if self.finished:
            return chunk.out(self.counters["status"])
        if self.k == 0:
            chunk.store(pb.t0, self.y, self.yp, self.modes)
            self.k = 1
        while self.k < pb.n_out and len(chunk) < max_rows:
            status = self._step(chunk)
            if status is not None:
                return chunk.out(status)
        if self.k >= pb.n_out:
            self._add_counters()
            self.probe = None
            self.finished = True
            self.counters["status"] = FINISHED
            return chunk.out(FINISHED)
        return chunk.out(RUNNING)

    # -- one step of advance: the driver's loop body ---------------------------------------------
    def _step(self, chunk: _Chunk) -> int | None:
        """Integrate to the next output time or stop, then act on what IDA returned; a stop status
        ends the chunk (None: go on)."""
        pb = self.pb
        tout, t_before = pb.output_time(self.k), self.t
        due = [blocks.next_time(spec, t_before) for spec in pb.blocks]   # blocks' scheduled events
        tstop = events.stop_time(pb, self.events.te_next, due, t_before)
        r, status = self._solve(tout, tstop)
        if status is not None:
            return status
        self.t = float(r.t)
        if events.recovery_due(r.status, self.counters, pb.max_recoveries, self.t, self.t_recovered):
            if self._recover(r, t_before):
                return None
        if r.status < 0:
            self._add_counters()
            return self._fail(int(r.status), float(r.t), r.message, r)
        self.y, self.yp = r.y, r.yp
        outcome = self._events_at(r, tstop, due, t_before, chunk.log)
        ended = next(((b, spec) for b, spec in enumerate(pb.blocks) if spec.terminated), None)
        if outcome is not None and not outcome.stop and ended is not None:
            return self._terminated(outcome, ended, chunk)
        if outcome is None:
            chunk.store(tout, self.y, self.yp, self.modes)
            self.k += 1
            return None
        return self._after_events(outcome, tout, chunk)

    def _terminated(self, outcome: events.Outcome, ended, chunk: _Chunk) -> int:
        """A block ended the run at its event (the driver's ``terminated``): the consistent state there
        is the last row, and the run is complete."""
        b, spec = ended
        if outcome.changed:
            self.counters["reinits"] += 1
            r2, err = self._init(self.t, self.y, self.yp)
            if err:
                return self._fail(INIT_FAILED, self.t, f"consistent initialisation failed at t={self.t!r}: {err}", r2)
            self.y, self.yp = r2.y, r2.yp
        chunk.store(self.t, self.y, self.yp, self.modes)
        self.k = self.pb.n_out
        self._add_counters()
        self.probe, self.finished = None, True
        self.counters.update(status=FINISHED, message=f"terminated at t = {self.t:.9g} s by external block {b}: "
                                                      f"{spec.terminated}")
        return FINISHED

    def _solve(self, tout: float, tstop: float):
        """IDASolve towards tout, stopping at tstop: (result, None), or (None, a failure status)."""
        try:
            return self.solver.step(tout, method="normal", tstop=tstop), None
        except (KeyError, RuntimeError) as exc:  # sksundae has no message for some IDA flags
            self._add_counters()
            return None, self._fail(-99, self.t, f"IDASolve failed ({exc})")
        except BlockError as exc:                # as the driver on a block's nonzero return
            self._add_counters()
            self.counters["fail_block"] = exc.block
            return None, self._fail(BLOCK_FAILED, self.t, f"external block {exc.block} failed: {exc}")

    def _reinit(self, t, y, yp):
        """A counted consistent re-initialisation: the new (y, yp), or None if it failed."""
        self._add_counters()
        self.counters["reinits"] += 1
        r, err = self._init(t, y, yp)
        return None if err else (r.y, r.yp)

    def _recover(self, r, t_before: float) -> bool:
        """The driver's recovery restart after a failed step; True if the run goes on."""
        t_failed = self.t
        self.t_recovered = t_failed
        restart = events.recover(self._reinit, (t_failed, np.array(r.y), np.array(r.yp)),
                                 (t_before, np.array(self.y), np.array(self.yp)), go_back=not self.pb.blocks)
        if restart is None:
            self.t = t_failed
            return False
        events.count_recovery(self.counters, t_failed)
        self.t, self.y, self.yp = restart
        return True

    def _events_at(self, r, tstop: float, due: list, t_before: float, log) -> events.Outcome | None:
        """The events where IDA stopped (a root, a scheduled time); None if it reached the output time."""
        pb = self.pb
        if r.status == events.ROOT_RETURN:
            fired = np.asarray(r.i_events[-1]).tolist()
            _forget_events(self.fns["events"])
            y = np.array(r.y)
            outcome = events.handle_roots(pb, self.events, fired, self.t, y, self.yp, self._actions, log)
        elif events.at_stop_time(r.status, self.t, tstop, pb.t_end):
            y = np.array(r.y)
            outcome = events.handle_stop_time(pb, self.events, self._block_events, due, t_before, self.t, y,
                                              self.yp, self._actions, log)
        elif r.status == events.TSTOP_RETURN and self.t == tstop == pb.t_end and pb.blocks:
            y = np.array(r.y)
            outcome = events.handle_end_points(pb, self.events, self._block_events, due, t_before, self.t, y,
                                               self.yp, self._actions, log)
            if outcome is None:
                return None
        else:
            return None
        self.y = y
        return outcome

    def _after_events(self, outcome: events.Outcome, tout: float, chunk: _Chunk) -> int | None:
        """Stop, or re-initialise after a change; store the row if the stop is at the output time."""
        if outcome.stop:
            self._add_counters()
            return self._fail(outcome.stop, self.t, "")
        if outcome.changed:
            self._add_counters()
            self.counters["reinits"] += 1
            r2, err = self._init(self.t, self.y, self.yp)
            if err:
                return self._fail(INIT_FAILED, self.t, f"consistent initialisation failed at t={self.t!r}: {err}", r2)
            self.y, self.yp = r2.y, r2.yp
        if events.row_due(tout, self.t):
            chunk.store(tout, self.y, self.yp, self.modes)
            self.k += 1
        return None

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
