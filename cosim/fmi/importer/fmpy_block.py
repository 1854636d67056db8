"""The reference backend's path to an FMU: the block functions of me_block.c written with fmpy's
methods (same calls, same order, same arithmetic), used by cosim.solver.blocks.PythonHooks when the
reference backend solves a scene with an FMU. Both paths drive the same FMU instance."""

from __future__ import annotations

import ctypes
import math

import numpy as np


class FmpyBlock:
    def __init__(self, fmu, layout, version: int):
        self.fmu, self.L, self.v = fmu, layout, version
        L = layout
        self.nx, self.nout, self.nalg, self.nin = len(L.vr_x), len(L.vr_out), len(L.vr_alg), len(L.vr_in)
        self.nr = self.nx + self.nout + self.nalg
        self.scale = np.asarray(L.scale, float)
        self.unknowns = list(L.vr_der) + list(L.vr_out) + list(L.vr_res)
        self.next_event = math.inf
        self.t0, self.k = 0.0, 0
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

    def _set_inputs(self, x):
        off = self.nr
        self._set_real(self.L.vr_in, np.asarray(x[off:off + self.nin]) / self.scale[off:off + self.nin])

    def _set_point(self, t, x):
        f, nx = self.fmu, self.nx
        f.setTime(t)
        self._set_inputs(x)
        if nx:
            xs = (ctypes.c_double * nx)(*(np.asarray(x[:nx]) / self.scale[:nx]))
            f.setContinuousStates(xs, nx)
        a = self.nx + self.nout
        self._set_real(self.L.vr_alg, np.asarray(x[a:a + self.nalg]) / self.scale[a:a + self.nalg])

    def _states(self) -> np.ndarray:
        nx = self.nx
        buf = (ctypes.c_double * max(nx, 1))()
        if nx:
            self.fmu.getContinuousStates(buf, nx)
        return np.array(buf[:nx])

    def _event_iteration(self):
        f = self.fmu
        for _ in range(self.L.max_iter):
            need, term, _nc, _vc, defined, tnext = (f.updateDiscreteStates() if self.v == 3
                                                    else f.newDiscreteStates())
            if term:
                raise RuntimeError("the FMU asked to terminate the simulation")
            self.next_event = tnext if defined else math.inf
            if not need:
                f.enterContinuousTimeMode()
                return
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

    # -- the block functions ------------------------------------------------------------------
    def residual(self, t, x, xp):
        if self.L.cs:
            return np.asarray(x[:self.nout]) - self.held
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
        res[nx + nout:] = r
        return res

    def jacobian(self, t, x, xp, cj):
        """(n_rows, n_dep): from directional derivatives, else finite differences over the declared
        dependencies (as me_block.c)."""
        nr, nx, nout = self.nr, self.nx, self.nout
        J = np.zeros((nr, nr + self.nin))
        if self.L.cs:
            J[np.arange(nout), np.arange(nout)] = 1.0
            return J
        if not self.L.has_dd:
            return self._fd_jacobian(t, np.asarray(x, float), np.asarray(xp, float), cj, J)
        self._set_point(t, x)
        for d in range(nr + self.nin):
            if nx <= d < nx + nout:
                J[d, d] = 1.0
                continue
            known = (self.L.vr_x[d] if d < nx else self.L.vr_alg[d - nx - nout] if d < nr
                     else self.L.vr_in[d - nr])
            if self.v == 3:
                sens = np.array(self.fmu.getDirectionalDerivative(self.unknowns, [known], [1.0]), float)
            else:
                sens = np.array(self.fmu.getDirectionalDerivative(self.unknowns, [known], [1.0]), float)
            inv = 1.0 / self.scale[d]
            J[:nx, d] = -self.scale[:nx] * sens[:nx] * inv
            J[nx:nx + nout, d] = -self.scale[nx:nx + nout] * sens[nx:nx + nout] * inv
            J[nx + nout:, d] = sens[nx + nout:] * inv
            if d < nx:
                J[d, d] += cj
        return J

    def _fd_jacobian(self, t, x, xp, cj, J):
        """me_block.c's fd_jacobian: finite differences over the declared dependencies only."""
        nr, nd = self.nr, self.nr + self.nin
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
        out = self.fmu.doStep(t, self.L.step)
        if self.v == 3 and out is not None and (out[1] or out[2]):
            raise RuntimeError(f"doStep at t={t!r} " + ("asked to terminate the simulation" if out[1]
                                                        else "returned early (not supported)"))
        self.pending = self.scale[:self.nout] * self._outputs()

    def event_update(self, t, x) -> bool:
        if self.L.cs:
            self.held = self.pending.copy()
            x[:self.nout] = self.held
            self.k += 1
            self._cs_step(t, x)
            return True
        self._set_point(t, x)
        self.fmu.enterEventMode()
        self._event_iteration()
        self._read_back(x)
        return True

    def next_time(self, t) -> float:
        tn = self.t0 + (self.k + 1) * self.L.step if self.L.cs else self.next_event
        return tn if tn > t else math.inf

    def start(self, t0, x) -> bool:
        f, L = self.fmu, self.L
        self.t0, self.k, self.next_event = t0, 0, math.inf
        f.reset()
        self._set_real(L.real_vr, L.real)
        if len(L.int_vr):
            (f.setInt32 if self.v == 3 else f.setInteger)(list(L.int_vr), [int(i) for i in L.ints])
        if len(L.bool_vr):
            f.setBoolean(list(L.bool_vr), [bool(b) for b in L.bools])
        self._set_real(L.hold_vr, L.hold)
        if self.v == 3:
            f.enterInitializationMode(tolerance=L.tolerance, startTime=t0)
        else:
            f.setupExperiment(tolerance=L.tolerance, startTime=t0)
            f.enterInitializationMode()
        self._set_inputs(x)
        if not L.cs and self.nalg:
            a = self.nx + self.nout
            self._set_real(L.vr_alg, np.asarray(x[a:a + self.nalg]) / self.scale[a:a + self.nalg])
        f.exitInitializationMode()
        if L.cs:
            self.held = self.scale[:self.nout] * self._outputs()
            x[:self.nout] = self.held
            self._cs_step(t0, x)
        else:
            self._event_iteration()
            self._read_back(x)
        return True
