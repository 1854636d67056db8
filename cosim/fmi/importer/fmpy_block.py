"""The reference backend's path to an FMU: the block functions of me_block.c written with fmpy's
methods (same calls, same order, same arithmetic), used by cosim.solver.blocks.PythonHooks when the
reference backend solves a scene with an FMU. Both paths drive the same FMU instance."""

from __future__ import annotations

import ctypes
import math

import numpy as np

from cosim.fmi.importer.archive import FmuError
from cosim.fmi.importer.native import TYPES
from cosim.solver.blocks import BlockTerminate

_INT_RANGE = {"Int8": (-128.0, 127.0), "UInt8": (0.0, 255.0), "Int16": (-32768.0, 32767.0), "UInt16": (0.0, 65535.0),
              "Int32": (-2147483648.0, 2147483647.0), "UInt32": (0.0, 4294967295.0),
              "Int64": (-9223372036854775808.0, 9223372036854774784.0), "UInt64": (0.0, 18446744073709549568.0),
              "Boolean": (-1.0, 1.0)}


def typed_value(code: int, v: float) -> float:
    """me_block.c's typed_value: the value a variable of type ``code`` takes for v."""
    name = TYPES[code]
    if name == "Float32":
        return float(np.float32(v))
    if name not in _INT_RANGE:
        return float(v)
    lo, hi = _INT_RANGE[name]
    r = float(np.rint(v))
    r = 0.0 if r != r else min(max(r, lo), hi)
    return (1.0 if r != 0.0 else 0.0) if name == "Boolean" else r


class FmpyBlock:
    def __init__(self, fmu, layout, version: int):
        self.fmu, self.L, self.v = fmu, layout, version
        L = layout
        self.nx, self.nout, self.nalg, self.nin = len(L.vr_x), len(L.vr_out), len(L.vr_alg), len(L.vr_in)
        self.ntout, self.ntin = len(L.vr_tout), len(L.vr_tin)
        self.nu = self.nx + self.nout + self.nalg          # the unknowns asked for directional derivatives
        self.nr = self.nu + self.ntout + int(L.time_row)
        self.t_held = np.zeros(self.ntout)
        self.t_pending = np.zeros(self.ntout)
        self.tin_set = np.zeros(self.ntin)
        self.tin_known = False
        self.ct_mode = False
        self.term_pending = ""
        self.scale = np.asarray(L.scale, float)
        self.unknowns = list(L.vr_der) + list(L.vr_out) + list(L.vr_res)
        self.next_event = math.inf
        self.t0, self.k, self.t_set = 0.0, 0, 0.0
        self.held = np.zeros(self.nout)
        self.pending = np.zeros(self.nout)

    # -- version-independent calls --------------------------------------------------------------
    def _set_real(self, vrs, values):
        if len(vrs):
            (self.fmu.setFloat64 if self.v == 3 else self.fmu.setReal)(list(vrs), [float(x) for x in values])

    def _get_real(self, vrs) -> np.ndarray:
        if not len(vrs):
            return np.zeros(0)
        return np.array((self.fmu.getFloat64 if self.v == 3 else self.fmu.getReal)(list(vrs)), float)

    def _typed(self, kind: str, code: int):
        """fmpy's getter or setter of a type code (FMI 2: Real, Integer, Boolean)."""
        name = TYPES[code] if self.v == 3 else {0: "Real", 10: "Boolean"}.get(code, "Integer")
        return getattr(self.fmu, kind + name)

    def _get_typed(self, code: int, vr: int) -> float:
        return float(self._typed("get", code)([vr])[0])

    def _set_typed(self, code: int, vr: int, value: float):
        name = TYPES[code]
        v = bool(value) if name == "Boolean" else value if name in ("Float64", "Float32") else int(value)
        self._typed("set", code)([vr], [v])

    def _set_typed_inputs(self, x):
        """me_block.c's set_typed_inputs: a discrete input that changes in continuous time is set in
        event mode, then the event iteration runs."""
        L, off, event = self.L, self.nr + self.nin, False
        for j in range(self.ntin):
            u = typed_value(L.tin_type[j], x[off + j] / self.scale[off + j])
            if self.tin_known and u == self.tin_set[j]:
                continue
            if L.tin_disc[j] and self.ct_mode and not event:
                self.fmu.enterEventMode()
                self.ct_mode, event = False, True
            try:
                self._set_typed(L.tin_type[j], L.vr_tin[j], u)
            except Exception as exc:
                self.tin_known = False
                raise RuntimeError(f"setting the input with value reference {L.vr_tin[j]} to {u!r}: {exc}") from None
            self.tin_set[j] = u
        self.tin_known = True
        if event and (why := self._event_iteration()):
            raise RuntimeError(why)   # a discrete input's event cannot end the run

    def _set_inputs(self, x):
        off = self.nr
        if self.ntin:
            self._set_typed_inputs(x)
        self._set_real(self.L.vr_in, np.asarray(x[off:off + self.nin]) / self.scale[off:off + self.nin])

    def _read_typed(self, x=None) -> np.ndarray:
        """The typed outputs (SI), also into their unknowns of x when given."""
        off, out = self.nu, np.empty(self.ntout)
        for j in range(self.ntout):
            v = self._get_typed(self.L.tout_type[j], self.L.vr_tout[j])
            if not math.isfinite(v):
                raise RuntimeError(f"FMU output with value reference {self.L.vr_tout[j]} is {v:g}")
            out[j] = self.scale[off + j] * v
        if x is not None:
            x[off:off + self.ntout] = out
        return out

    def _set_point(self, t, x):
        f, nx = self.fmu, self.nx
        f.setTime(t)
        self.t_set = t
        self._set_inputs(x)
        if nx:
            xs = (ctypes.c_double * nx)(*(np.asarray(x[:nx]) / self.scale[:nx]))
            f.setContinuousStates(xs, nx)
        a = self.nx + self.nout
        self._set_real(self.L.vr_alg, np.asarray(x[a:a + self.nalg]) / self.scale[a:a + self.nalg])

    def _fmi2_terminated(self) -> bool:
        """FMI 2 CS: whether a discarded step is the FMU asking to end the run (fmi2Terminated)."""
        try:
            return self.fmu.getBooleanStatus(3)   # fmi2StatusKind fmi2Terminated
        except Exception:
            return False

    def _states(self) -> np.ndarray:
        nx = self.nx
        buf = (ctypes.c_double * max(nx, 1))()
        if nx:
            self.fmu.getContinuousStates(buf, nx)
        return np.array(buf[:nx])

    def _event_iteration(self) -> str:
        """me_block.c's event_iteration: to a fixed point, then continuous time; why the FMU ends the
        run, or "" """
        f = self.fmu
        for _ in range(self.L.max_iter):
            need, term, _nc, _vc, defined, tnext = (f.updateDiscreteStates() if self.v == 3
                                                    else f.newDiscreteStates())
            self.next_event = tnext if defined else math.inf
            if term or not need:   # term: the run ends here (event_update raises BlockTerminate)
                f.enterContinuousTimeMode()
                self.ct_mode = True
                return f"the FMU asked to terminate the simulation at t={self.t_set!r} (terminateSimulation)" if term else ""
        raise RuntimeError(f"the event iteration did not reach a fixed point in {self.L.max_iter} rounds")

    def _outputs(self) -> np.ndarray:
        y = self._get_real(self.L.vr_out)
        bad = np.flatnonzero(~np.isfinite(y))
        if len(bad):
            raise RuntimeError(f"FMU output {self.L.out_names[bad[0]]!r} is {y[bad[0]]:g}: leave it out of the "
                               f"DAE with outputs = [...]")
        return y

    def _read_back(self, x):
        nx = self.nx
        x[:nx] = self.scale[:nx] * self._states()
        x[nx:nx + self.nout] = self.scale[nx:nx + self.nout] * self._outputs()
        self.t_held = self._read_typed(x)

    # -- the block functions ------------------------------------------------------------------
    def residual(self, t, x, xp):
        if self.L.cs:
            res = np.concatenate([np.asarray(x[:self.nout]) - self.held,
                                  np.asarray(x[self.nout:self.nout + self.ntout]) - self.t_held, [0.0] * self.L.time_row])
            if self.L.time_row:
                res[-1] = x[self.nr - 1] - t
            return res
        nx, nout = self.nx, self.nout
        self._set_point(t, x)
        dx = (ctypes.c_double * max(nx, 1))()
        if nx:
            (self.fmu.getContinuousStateDerivatives if self.v == 3 else self.fmu.getDerivatives)(dx, nx)
        y = self._outputs()
        r = self._get_real(self.L.vr_res)
        res = np.empty(self.nr)
        res[:nx] = np.asarray(xp[:nx]) - self.scale[:nx] * np.array(dx[:nx])
        res[nx:nx + nout] = np.asarray(x[nx:nx + nout]) - self.scale[nx:nx + nout] * y
        res[nx + nout:self.nu] = r
        L, off = self.L, self.nu
        for j in range(self.ntout):
            got = self.t_held[j] if L.tout_disc[j] else self.scale[off + j] * self._get_typed(L.tout_type[j], L.vr_tout[j])
            res[off + j] = x[off + j] - got
        if L.time_row:
            res[-1] = x[self.nr - 1] - t
        return res

    def jacobian(self, t, x, xp, cj):
        """(n_rows, n_dep): from directional derivatives, else finite differences over the declared
        dependencies (as me_block.c)."""
        nr, nx, nout, nu = self.nr, self.nx, self.nout, self.nu
        J = np.zeros((nr, nr + self.nin + self.ntin))
        if self.L.cs:
            J[np.arange(nr), np.arange(nr)] = 1.0
            return J
        if not self.L.has_dd:
            return self._fd_jacobian(t, np.asarray(x, float), np.asarray(xp, float), cj, J)
        self._set_point(t, x)
        for d in range(nr + self.nin + self.ntin):
            if nx <= d < nx + nout or nu <= d < nr:
                J[d, d] = 1.0
                continue
            if d >= nr + self.nin:
                continue
            known = (self.L.vr_x[d] if d < nx else self.L.vr_alg[d - nx - nout] if d < nu
                     else self.L.vr_in[d - nr])
            if self.v == 3:
                sens = np.array(self.fmu.getDirectionalDerivative(self.unknowns, [known], [1.0]), float)
            else:
                sens = np.array(self.fmu.getDirectionalDerivative(self.unknowns, [known], [1.0]), float)
            inv = 1.0 / self.scale[d]
            J[:nx, d] = -self.scale[:nx] * sens[:nx] * inv
            J[nx:nx + nout, d] = -self.scale[nx:nx + nout] * sens[nx:nx + nout] * inv
            J[nx + nout:nu, d] = sens[nx + nout:nu] * inv
            if d < nx:
                J[d, d] += cj
        return J

    def _fd_jacobian(self, t, x, xp, cj, J):
        """me_block.c's fd_jacobian: finite differences over the declared dependencies only."""
        nr, nd = self.nr, self.nr + self.nin + self.ntin
        mask = np.asarray(self.L.mask, bool).reshape(nd, nr).T
        typical = self.L.typical
        f0 = self.residual(t, x, xp)
        fx, fxp = x.copy(), xp.copy()
        for d in range(nd):
            if not mask[:, d].any():
                continue
            scale = abs(x[d]) if abs(x[d]) > typical[d] else typical[d]
            step = math.sqrt(np.finfo(float).eps) * scale
            fx[d], fxp[d] = x[d] + step, xp[d] + cj * step
            col = self.residual(t, fx, fxp)
            J[:, d] = np.where(mask[:, d], (col - f0) / step, 0.0)
            fx[d], fxp[d] = x[d], xp[d]
        return J

    def events(self, t, x, xp):
        nz = self.L.nz
        g = np.ones(nz + 1)
        if nz:
            self._set_point(t, x)
            buf = (ctypes.c_double * nz)()
            self.fmu.getEventIndicators(buf, nz)
            g[:nz] = buf[:nz]
        return g

    def _cs_step(self, t, x):
        self._set_inputs(x)
        try:
            out = self.fmu.doStep(t, self.L.step)
        except Exception as exc:
            if not (self.v == 2 and getattr(exc, "status", None) == 2 and self._fmi2_terminated()):
                raise
            out = None
            self.term_pending = f"the FMU asked to terminate the simulation in doStep from t={t!r} (fmi2Terminated)"
        if self.v == 3 and out is not None and (out[1] or out[2]):
            if out[1]:   # the run ends when this step does
                self.term_pending = (f"the FMU asked to terminate the simulation in doStep from t={t!r} "
                                     f"(terminateSimulation)")
            else:
                raise RuntimeError(f"doStep at t={t!r} returned early (not supported)")
        self.pending = self.scale[:self.nout] * self._outputs()
        self.t_pending = self._read_typed()

    def event_update(self, t, x) -> bool:
        if self.L.cs:
            self.held = self.pending.copy()
            x[:self.nout] = self.held
            self.t_held = self.t_pending.copy()
            x[self.nout:self.nout + self.ntout] = self.t_held
            self.k += 1
            if self.term_pending:   # the step that asked for it has ended
                raise BlockTerminate(self.term_pending)
            self._cs_step(t, x)
            return True
        self._set_point(t, x)
        self.fmu.enterEventMode()
        self.ct_mode = False
        why = self._event_iteration()
        self._read_back(x)
        if why:
            raise BlockTerminate(why)
        return True

    def next_time(self, t) -> float:
        tn = self.t0 + (self.k + 1) * self.L.step if self.L.cs else self.next_event
        return tn if tn > t else math.inf

    def start(self, t0, x) -> bool:
        f, L = self.fmu, self.L
        self.t0, self.k, self.next_event, self.t_set = t0, 0, math.inf, t0
        self.tin_known, self.ct_mode, self.term_pending = False, False, ""
        if L.time_row:
            x[self.nr - 1] = t0
        f.reset()
        self._set_real(L.real_vr, L.real)
        if len(L.int_vr):
            (f.setInt32 if self.v == 3 else f.setInteger)(list(L.int_vr), [int(i) for i in L.ints])
        if len(L.bool_vr):
            f.setBoolean(list(L.bool_vr), [bool(b) for b in L.bools])
        self._set_real(L.hold_vr, L.hold)
        if self.v == 3:
            f.enterInitializationMode(tolerance=L.tolerance, startTime=t0, stopTime=L.stop_time)
        else:
            f.setupExperiment(tolerance=L.tolerance, startTime=t0, stopTime=L.stop_time)
            f.enterInitializationMode()
        self._set_inputs(x)
        if not L.cs and self.nalg:
            a = self.nx + self.nout
            self._set_real(L.vr_alg, np.asarray(x[a:a + self.nalg]) / self.scale[a:a + self.nalg])
        f.exitInitializationMode()
        if L.cs:
            self.held = self.scale[:self.nout] * self._outputs()
            x[:self.nout] = self.held
            self.t_held = self._read_typed()
            x[self.nout:self.nout + self.ntout] = self.t_held
            self._cs_step(t0, x)
        else:
            if why := self._event_iteration():
                raise RuntimeError(f"{why}, at its start")
            self._read_back(x)
        return True


def instantiate(where: dict, note=lambda what: None):
    """Load the FMU's binary and instantiate it (fmpy); the first native code of the FMU that runs.
    ``where``: version, token, kind, identifier, folder, name, path; ``note(call)`` is told each
    phase before it runs (a worker's trace)."""
    if where["version"] == 3:
        from fmpy.fmi3 import FMU3Model, FMU3Slave   # fmpy: a heavy optional dependency, loaded when an FMU runs
        cls = FMU3Slave if where["kind"] == "CoSimulation" else FMU3Model
        call = "fmi3InstantiateCoSimulation" if where["kind"] == "CoSimulation" else "fmi3InstantiateModelExchange"
    else:
        from fmpy.fmi2 import FMU2Model, FMU2Slave   # likewise
        cls = FMU2Slave if where["kind"] == "CoSimulation" else FMU2Model
        call = "fmi2Instantiate"
    try:
        note("loading the FMU's binary (dlopen)")
        fmu = cls(guid=where["token"], unzipDirectory=where["folder"], modelIdentifier=where["identifier"],
                  instanceName=where["name"])
        note(call)
        fmu.instantiate()
    except Exception as exc:
        raise FmuError(f"{where['path']}: cannot load or instantiate the FMU: {exc}") from None
    return fmu
