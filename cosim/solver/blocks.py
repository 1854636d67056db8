"""External blocks: components whose rows are computed by native code with a C ABI (the
``cosim_block`` struct of cosim/solver/native/cosim_model.h) -- a block written in C for a test, and
later an FMU adapter.

A block component declares its states, algebraics and inputs like any component and sets
``external = True``; instead of ``equations()`` it names a shared library and a factory
function ``cosim_block *factory(const double *params, int n_params)``. The assembly gives the
block its rows, the variables its rows depend on (its own unknowns, then its inputs, which
must be wired to states or algebraics) and a dense Jacobian block over those dependencies;
the native driver calls it through function pointers (no Python in the inner loop) and the
reference backend through ctypes, with the same arithmetic: the block sees physical values
x = nominal * z, its rows are divided by their nominals, and without a Jacobian function the
driver takes finite differences over the declared dependencies.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.compiler.external import BlockError
from cosim.compiler.system import EventInfo
from cosim.core.component import Component

_c_int, _c_double, _c_void_p = ctypes.c_int, ctypes.c_double, ctypes.c_void_p
_DP = ctypes.POINTER(ctypes.c_double)
_RES = ctypes.CFUNCTYPE(_c_int, _c_void_p, _c_double, _DP, _DP, _DP)
_JAC = ctypes.CFUNCTYPE(_c_int, _c_void_p, _c_double, _DP, _DP, _c_double, _DP)
_EV = ctypes.CFUNCTYPE(_c_int, _c_void_p, _c_double, _DP, _DP, _DP)
_UPD = ctypes.CFUNCTYPE(_c_int, _c_void_p, _c_double, _DP, ctypes.POINTER(_c_int))
_FREE = ctypes.CFUNCTYPE(None, _c_void_p)
_NEXT = ctypes.CFUNCTYPE(_c_double, _c_void_p, _c_double)
_START = ctypes.CFUNCTYPE(_c_int, _c_void_p, _c_double, _DP, ctypes.POINTER(_c_int))


class _Block(ctypes.Structure):
    _fields_ = [("self", _c_void_p), ("n_rows", _c_int), ("rows", _c_void_p), ("n_dep", _c_int),
                ("dep", _c_void_p), ("n_ev", _c_int), ("residual", _c_void_p), ("jacobian", _c_void_p),
                ("events", _c_void_p), ("event_update", _c_void_p), ("free", _c_void_p),
                ("next_time", _c_void_p), ("start", _c_void_p), ("quiet_next_time", _c_int),
                ("message", _c_void_p)]


#: called with a run's wall-clock deadline (``time.monotonic()`` seconds, None: no limit) when it
#: starts solving, and with None when it ends: blocks whose code runs in another process (an
#: isolated FMU, cosim.fmi.importer.worker) bound their calls by it and watch for Ctrl-C / SIGTERM
LIMIT_HOOKS: list = []


@contextlib.contextmanager
def call_limits(deadline: float | None):
    """While a run solves: the LIMIT_HOOKS know its deadline (see there)."""
    for hook in LIMIT_HOOKS:
        hook(deadline if deadline is not None else math.inf)
    try:
        yield
    finally:
        for hook in LIMIT_HOOKS:
            hook(None)


#: event_update's return value (cosim_model.h's COSIM_BLOCK_TERMINATE): the block ends the run here
BLOCK_TERMINATE = 2


class BlockTerminate(Exception):
    """Raised by a block's Python twin from ``event_update``: the run ends here, completed (an FMU's
    terminateSimulation); the message says why."""


@contextlib.contextmanager
def _evaluating(b: int, spec):
    """Any failure inside block b's evaluation becomes a BlockError naming it (the reference
    backend stops the run with it, as the driver does on a nonzero return)."""
    try:
        yield
    except BlockError as exc:
        exc.block = b
        raise
    except Exception as exc:
        spec.error = f"{type(exc).__name__}: {exc}"
        raise BlockError(spec.error, b) from None


@dataclass(eq=False)
class BlockSpec:
    """One instantiated block and its place in the system."""

    component: str
    rows: list[int]
    deps: list[int]
    n_ev: int
    events: list = field(default_factory=list)
    jac_slots: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    _struct: object = None
    _lib: object = None
    _keep: dict = field(default_factory=dict)
    #: the reference backend's own implementation of the block (e.g. an FMU through fmpy), with the
    #: struct's functions as methods on NumPy arrays: residual(t, x, xp), jacobian(t, x, xp, cj) or
    #: None, events(t, x, xp), event_update(t, x) -> changed, next_time(t), start(t0, x) -> changed;
    #: None: the struct
    python: object = None
    error: str = ""          # the reference path's last failure, quoted in the message
    terminated: str = ""     # why the block ended the run at its last event (BlockTerminate), or ""

    def pointer(self) -> int:
        return ctypes.addressof(self._struct)

    def __getstate__(self):   # a block is native memory: rebuild it from its component instead
        raise TypeError(f"the external block of component '{self.component}' cannot be pickled")

    def __del__(self):
        s = self._struct
        if s is not None and s.free:
            try:
                _FREE(s.free)(s.self)
            except Exception:  # interpreter shutdown
                pass
            self._struct = None


class ExternalBlock(Component):
    """Base of components computed by a native block. Subclasses declare states, algebraics and
    inputs, and ``library`` (path of the shared library), ``factory`` (its creating function)
    and ``block_parameters()`` (the numbers handed to the factory)."""

    external = True
    library: str = ""
    factory: str = ""

    def block_parameters(self) -> list[float]:
        return []

    def block_spec(self, rows, deps, number: int) -> BlockSpec:
        """Instantiate the block as the system's block ``number`` (its events update it)."""
        path = Path(self.library)
        try:
            lib = ctypes.CDLL(str(path))
            make = getattr(lib, self.factory)
        except (OSError, AttributeError) as exc:
            raise BlockError(f"component '{self.name}': cannot load block {self.factory!r} from {path}: {exc}") from None
        make.restype = ctypes.POINTER(_Block)
        make.argtypes = [_c_void_p, _c_int]
        params = np.ascontiguousarray(self.block_parameters() or [0.0], dtype=float)
        ptr = make(params.ctypes.data, len(self.block_parameters()))
        if not ptr:
            raise BlockError(f"component '{self.name}': the block factory {self.factory!r} returned NULL")
        struct = ptr.contents
        n_rows = len(self.states) + len(self.algebraics)
        if struct.n_rows != n_rows or struct.n_dep != len(deps) or not struct.residual:
            raise BlockError(f"component '{self.name}': the block has {struct.n_rows} rows and {struct.n_dep} "
                             f"dependencies, the component declares {n_rows} rows and {len(deps)} dependencies")
        keep = {"rows": np.ascontiguousarray(rows, np.int32), "deps": np.ascontiguousarray(deps, np.int32)}
        struct.rows = keep["rows"].ctypes.data
        struct.dep = keep["deps"].ctypes.data
        spec = BlockSpec(self.name, list(rows), list(deps), int(struct.n_ev), _struct=struct, _lib=lib, _keep=keep)
        spec.events = [EventInfo(self.name, f"indicator{i}", 0, -1, (), -1, number) for i in range(struct.n_ev)]
        return spec


# -- the reference backend's path: the same arithmetic through ctypes ------------------------------

def _call_residual(spec, t, x, xp):
    if spec.python is not None:
        return np.asarray(spec.python.residual(t, x, xp), float)
    s = spec._struct
    out = np.empty(s.n_rows)
    if _RES(s.residual)(s.self, t, _ptr(x), _ptr(xp), _ptr(out)) != 0:
        raise BlockError(spec.component)
    return out


def _ptr(a):
    return a.ctypes.data_as(_DP)


class PythonHooks:
    """post_residual / post_jacobian / post_events for the generated Python model."""

    def __init__(self, problem):
        self.pb = problem
        self.nom = np.asarray(problem.nominal, float)
        self.rnom = np.asarray(problem.row_nominal, float)

    def _gather(self, spec, y, yp):
        d = np.asarray(spec.deps, dtype=np.intp)
        y, yp = np.asarray(y, float), np.asarray(yp, float)
        return np.ascontiguousarray(y[d] * self.nom[d]), np.ascontiguousarray(yp[d] * self.nom[d])

    def residual(self, t, y, yp, res):
        for b, spec in enumerate(self.pb.blocks):
            x, xp = self._gather(spec, y, yp)
            with _evaluating(b, spec):
                r = _call_residual(spec, t, x, xp)
            for k, row in enumerate(spec.rows):
                res[row] = r[k] / self.rnom[row]

    def jacobian(self, t, y, yp, cj, jv):
        for b, spec in enumerate(self.pb.blocks):
            with _evaluating(b, spec):
                self._block_jacobian(spec, t, y, yp, cj, jv)

    def _block_jacobian(self, spec, t, y, yp, cj, jv):
        s = spec._struct
        x, xp = self._gather(spec, y, yp)
        nr, nd = s.n_rows, s.n_dep
        J = np.empty(nr * nd)
        pj = spec.python.jacobian(t, x, xp, cj) if spec.python is not None else None
        if pj is not None:
            J[:] = np.asarray(pj, float).ravel(order="F")
        elif spec.python is None and s.jacobian:
            if _JAC(s.jacobian)(s.self, t, _ptr(x), _ptr(xp), cj, _ptr(J)) != 0:
                raise BlockError(spec.component)
        else:   # as the C driver: perturb x by dx and xp by cj dx together
            base = _call_residual(spec, t, x, xp)
            for d in range(nd):
                x0, xp0 = x[d], xp[d]
                scale = abs(x0) if abs(x0) > self.nom[spec.deps[d]] else self.nom[spec.deps[d]]
                dx = math.sqrt(np.finfo(float).eps) * scale
                x[d], xp[d] = x0 + dx, xp0 + cj * dx
                col = _call_residual(spec, t, x, xp)
                J[nr * d:nr * (d + 1)] = (col - base) / dx
                x[d], xp[d] = x0, xp0
        for d in range(nd):
            for k in range(nr):
                jv[spec.jac_slots[k + nr * d]] += J[k + nr * d] * self.nom[spec.deps[d]] / self.rnom[spec.rows[k]]

    def events(self, t, y, yp, g):
        off = self.pb.n_root_events - sum(b.n_ev for b in self.pb.blocks)
        for b, spec in enumerate(self.pb.blocks):
            s = spec._struct
            if not s.n_ev:
                continue
            x, xp = self._gather(spec, y, yp)
            out = np.empty(s.n_ev)
            with _evaluating(b, spec):
                if spec.python is not None:
                    out[:] = spec.python.events(t, x, xp)
                elif _EV(s.events)(s.self, t, _ptr(x), _ptr(xp), _ptr(out)) != 0:
                    raise BlockError(spec.component)
            g[off:off + s.n_ev] = out
            off += s.n_ev

    def hooks(self) -> dict:
        return {"post_residual": self.residual, "post_jacobian": self.jacobian, "post_events": self.events}


def _update_deps(problem, b: int, t: float, y: np.ndarray, method: str, fn_type):
    """Call block b's ``event_update`` or ``start`` (the Python twin's method, else the struct's
    function) on the physical values of its dependencies, and write them back to y if it says so;
    (ok, changed). A missing optional hook is a success without change."""
    spec = problem.blocks[b]
    s = spec._struct
    fn = getattr(s, method)
    if spec.python is None and not fn:
        return method == "start", False
    nom = np.asarray(problem.nominal, float)
    d = np.asarray(spec.deps, dtype=np.intp)
    x = np.ascontiguousarray(y[d] * nom[d])
    changed = _c_int(0)
    if spec.python is not None:
        try:
            changed.value = int(bool(getattr(spec.python, method)(t, x)))
        except BlockTerminate as exc:
            if method != "event_update":
                spec.error = str(exc)
                return False, False
            spec.terminated, changed.value = str(exc), 1
        except Exception as exc:
            spec.error = str(exc)
            return False, False
    else:
        rc = fn_type(fn)(s.self, t, _ptr(x), ctypes.byref(changed))
        if rc == BLOCK_TERMINATE and method == "event_update":
            spec.terminated = "the block ended the run"
        elif rc != 0:
            return False, False
    if changed.value:
        y[d] = x / nom[d]
    return True, bool(changed.value)


def event_update(problem, b: int, t: float, y: np.ndarray, yp: np.ndarray) -> tuple[bool, bool]:
    """Call block b's event update on y (in place); (ok, changed)."""
    return _update_deps(problem, b, t, y, "event_update", _UPD)


def next_time(spec, t: float) -> float:
    """The block's next scheduled event after t (inf: none), as the driver asks for it."""
    if spec.python is not None:
        return float(spec.python.next_time(t))
    s = spec._struct
    return float(_NEXT(s.next_time)(s.self, t)) if s.next_time else math.inf


def start(problem, b: int, t0: float, y: np.ndarray, yp: np.ndarray) -> bool:
    """Block b's start hook (every start and restart) on y (in place); False on failure."""
    return _update_deps(problem, b, t0, y, "start", _START)[0]
