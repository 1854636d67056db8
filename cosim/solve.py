"""The reference backend: scikit-sundae's IDA with the generated Python model.

The only module that imports sksundae. It drives IDA with exactly the call sequence of the
compiled driver (``cosim/native/ida_driver.c``): ``IDA_NORMAL`` to each output time with
the stop time at the end of the run, and at a root the mode transitions of the fired events applied, followed by a
re-initialisation (IDAReInit + IDACalcIC) only if a mode changed. Same calls, same
residual bits, same steps.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
from sksundae.ida import IDA

from cosim import codegen
from cosim.events import EventBook

_ROOT_RETURN = 2


def too_close(t_next: float, t_now: float) -> bool:
    """True if IDA would refuse t_next as too close to t_now (IDASolve's first-call test);
    the event root then lies on the output time and its restart state is recorded as that
    output (the compiled driver applies the same test)."""
    gap = abs(t_next - t_now)
    return gap == 0.0 or gap < 2.0 * np.finfo(float).eps * (abs(t_now) + abs(t_next))


def solve(system, settings, t_out: np.ndarray, fns: dict | None = None) -> dict:
    """Integrate ``system`` over ``t_out``; returns the same record as the native backend.
    ``fns``: the loaded Python model, if the caller already has it."""
    fns = fns or codegen.load_python(system.python_source())
    n, n_out = system.n, len(t_out)
    modes = [int(m) for m in system.mode0]        # the userdata: mutated in place at events
    ev = fns["events"]
    n_events = len(system.events)
    if n_events:
        ev.direction = [int(e.direction) for e in system.events]
        ev.terminal = [True] * n_events
    options = dict(
        userdata=modes, calc_initcond="yp0", calc_init_dt=settings.calc_init_dt,
        algebraic_idx=system.algebraic_idx or None, first_step=settings.first_step,
        min_step=settings.min_step, max_step=settings.max_step, rtol=settings.rtol,
        atol=np.full(n, settings.atol_fraction), linsolver="dense", max_order=settings.max_order,
        max_num_steps=settings.max_num_steps, max_nonlin_iters=settings.max_nonlin_iters,
        max_conv_fails=settings.max_conv_fails, jacfn=fns["jacobian"])
    if n_events:
        options.update(eventsfn=ev, num_events=n_events)
    solver = IDA(fns["residual"], **options)

    y_out = np.empty((n_out, n))
    yp_out = np.empty((n_out, n))
    modes_out = np.empty((n_out, len(modes)), dtype=np.int32)
    book = EventBook(system, settings, modes)
    counters = {"reinits": 0}
    t_end = float(t_out[-1])

    def restart(t, y, yp):
        try:
            r = solver.init_step(t, y, yp)
        except RuntimeError as exc:   # sksundae raises when IDACalcIC fails
            return None, f"consistent initialisation failed at t={t!r}: {exc}"
        if not r.success:
            return r, f"consistent initialisation failed at t={t!r}: {r.message}"
        return r, None

    def finish(k, status, message="", t_fail=None, fail_var=-1):
        return {"y": y_out[:k], "yp": yp_out[:k], "modes": modes_out[:k], **book.arrays(),
                "stats": {**counters, **book.stats(), "status": status, "message": message,
                          "t_fail": t_fail, "fail_var": fail_var, "n_done": k}}

    r, err = restart(float(t_out[0]), system.z0, np.zeros(n))
    if err:
        return finish(0, -100, err, float(t_out[0]), _fastest(r, settings))
    probe = _IdaCounters(solver)
    y_out[0], yp_out[0], modes_out[0] = r.y, r.yp, modes
    k = 1
    while k < n_out:
        try:
            r = solver.step(float(t_out[k]), method="normal", tstop=t_end)
        except (KeyError, RuntimeError) as exc:  # sksundae has no message for some IDA flags
            probe.add(counters)
            return finish(k, -99, f"IDASolve failed ({exc})", float(t_out[k - 1]), -1)
        if r.status < 0:
            probe.add(counters)
            return finish(k, int(r.status), r.message, float(r.t), _fastest(r, settings))
        if r.status == _ROOT_RETURN:
            changed, stop = book.handle(float(r.t), r.i_events[-1])
            _forget_events(ev)
            if stop:
                probe.add(counters)
                return finish(k, stop, book.message, float(r.t), -1)
            if changed:
                probe.add(counters)              # IDAReInit resets IDA's counters
                counters["reinits"] += 1
                t_root = float(r.t)
                r, err = restart(t_root, r.y, r.yp)
                if err:
                    return finish(k, -100, err, t_root, _fastest(r, settings))
            if too_close(float(t_out[k]), float(r.t)):
                # the root lies on the output time: asking IDA for it again would be refused
                # after a re-initialisation, or return the same root forever without one
                y_out[k], yp_out[k], modes_out[k] = r.y, r.yp, modes
                k += 1
            continue
        y_out[k], yp_out[k], modes_out[k] = r.y, r.yp, modes
        k += 1
    probe.add(counters)
    return finish(k, 0, "", None, -1)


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


def _fastest(r, settings) -> int:
    """Index of the variable changing fastest relative to its tolerance (failure diagnosis)."""
    if r is None:
        return -1
    y, yp = np.atleast_1d(r.y), np.atleast_1d(r.yp)
    if y.size == 0:
        return -1
    weight = settings.atol_fraction + settings.rtol * np.abs(y)
    score = np.where(np.isfinite(yp), np.abs(yp) / weight, np.inf)
    return int(np.argmax(score))
