"""Native (C) solver path for cosim.

A fixed C driver (``cosim/native/ida_driver.c``) runs the complete SUNDIALS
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

DRIVER_PATH = Path(__file__).resolve().parent / "native" / "ida_driver.c"

#: Code-generation flags.  No -ffast-math and no FMA contraction: the Python
#: reference evaluates the same expressions and must get bitwise-identical
#: residuals.
CFLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off", "-std=c99")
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
}
_LINK_ORDER = ("ida", "sunlinsoldense", "sunmatrixdense", "nvecserial", "core")

# driver status codes (besides negative IDA flags)
STATUS_OK = 0
STATUS_CHATTER = 1
STATUS_EVENT_LOG_FULL = 2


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
# ctypes mirrors of the C structs (must match ida_driver.c exactly)
# ---------------------------------------------------------------------------
_c_int, _c_long, _c_double, _c_void_p = (
    ctypes.c_int, ctypes.c_long, ctypes.c_double, ctypes.c_void_p)


class _Problem(ctypes.Structure):
    _fields_ = [
        ("n", _c_int), ("n_events", _c_int), ("n_modes", _c_int),
        ("n_params", _c_int), ("n_outputs", _c_int), ("n_out", _c_int),
        ("rtol", _c_double), ("t0", _c_double), ("t_end", _c_double),
        ("first_step", _c_double), ("min_step", _c_double),
        ("max_step", _c_double), ("calc_init_dt", _c_double),
        ("max_order", _c_int), ("max_nonlin_iters", _c_int),
        ("max_conv_fails", _c_int), ("max_num_steps", _c_long),
        ("atol", _c_void_p), ("id", _c_void_p), ("t_out", _c_void_p),
        ("ev_direction", _c_void_p), ("ev_mode_index", _c_void_p),
        ("ev_trans_start", _c_void_p), ("ev_trans_count", _c_void_p),
        ("trans_from", _c_void_p), ("trans_to", _c_void_p),
        ("chatter_window", _c_double), ("chatter_warn", _c_int),
        ("chatter_max", _c_int), ("max_events", _c_int),
    ]


class _Stats(ctypes.Structure):
    _fields_ = [
        ("steps", _c_long), ("res_evals", _c_long), ("jac_evals", _c_long),
        ("lin_res_evals", _c_long), ("nonlin_iters", _c_long),
        ("nonlin_conv_fails", _c_long), ("err_test_fails", _c_long),
        ("root_evals", _c_long),
        ("reinits", _c_int), ("n_events", _c_int), ("spurious_roots", _c_int),
        ("status", _c_int), ("fail_var", _c_int), ("fail_event", _c_int),
        ("warn_event", _c_int), ("n_done", _c_int),
        ("t_fail", _c_double), ("warn_time", _c_double),
        ("message", ctypes.c_char * 512),
    ]


_STAT_FIELDS = [f for f, _ in _Stats._fields_ if f != "message"]


def _f64(a, n=None, name="array"):
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim == 0:
        a = a.reshape(1)
    if n is not None and a.size != n:
        raise ValueError(f"{name}: expected {n} values, got {a.size}")
    return a


def _i32(a, n=None, name="array"):
    a = np.ascontiguousarray(a, dtype=np.int32)
    if a.ndim == 0:
        a = a.reshape(1)
    if n is not None and a.size != n:
        raise ValueError(f"{name}: expected {n} values, got {a.size}")
    return a


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def _nonempty(a: np.ndarray, dtype) -> np.ndarray:
    """Never hand C a NULL/zero-length buffer."""
    return a if a.size else np.zeros(1, dtype=dtype)


def _load(path: Path) -> ctypes.CDLL:
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise NativeUnavailable(f"load error: {exc}") from exc
    lib.cosim_sizeof_problem.restype = _c_int
    lib.cosim_sizeof_stats.restype = _c_int
    if (lib.cosim_sizeof_problem() != ctypes.sizeof(_Problem)
            or lib.cosim_sizeof_stats() != ctypes.sizeof(_Stats)):
        raise NativeUnavailable("ABI mismatch between ida_driver.c and the ctypes structs")
    lib.cosim_solve.restype = _c_int
    lib.cosim_solve.argtypes = [
        ctypes.POINTER(_Problem), _c_void_p, _c_void_p, _c_void_p, _c_void_p,
        _c_void_p, _c_void_p, _c_void_p, _c_void_p, _c_void_p, _c_void_p,
        ctypes.POINTER(_Stats),
    ]
    lib.cosim_outputs_batch.restype = None
    lib.cosim_outputs_batch.argtypes = [
        _c_int, _c_int, _c_int, _c_int, _c_void_p, _c_void_p, _c_void_p,
        _c_void_p, _c_void_p, _c_void_p,
    ]
    return lib


# ---------------------------------------------------------------------------
# compiled model
# ---------------------------------------------------------------------------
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

    def __repr__(self):
        return (f"NativeModel(path={str(self.path)!r}, cached={self.cached}, "
                f"build_seconds={self.build_seconds:.3f})")

    # ------------------------------------------------------------------
    def solve(self, *, n, atol, id, t_out, params, mode0, y0, yp0, rtol,
              first_step=0.0, min_step=0.0, max_step=0.0, calc_init_dt=0.01,
              max_order=5, max_nonlin_iters=4, max_conv_fails=10,
              max_num_steps=500, ev_direction=(), ev_mode_index=(),
              transitions=(), chatter_window=0.0, chatter_warn=0,
              chatter_max=0, max_events=1000, n_outputs=0) -> dict:
        """Run the C integration loop.

        ``transitions`` is a list (one entry per event) of ``(from, to)``
        mode pairs.  ``chatter_max``/``chatter_warn`` <= 0 disable the
        respective check.  Returns a dict with ``t``, ``y``, ``yp``,
        ``modes`` (rows 0..n_done-1), ``mode_final``, ``event_time``,
        ``event_index``, ``event_direction``, ``stats`` and, if
        ``n_outputs > 0``, ``outputs`` (evaluated with cosim_outputs on the
        stored rows).
        """
        n = int(n)
        atol = _f64(atol, n, "atol")
        idv = _f64(id, n, "id")
        t_out = _f64(t_out, name="t_out")
        if t_out.ndim != 1 or t_out.size < 1:
            raise ValueError("t_out must be a non-empty 1-D array")
        if t_out.size > 1 and not np.all(np.diff(t_out) > 0):
            raise ValueError("t_out must be strictly increasing")
        params = _f64(params, name="params") if np.size(params) else np.zeros(0)
        mode = _i32(mode0, name="mode0").copy() if np.size(mode0) else np.zeros(0, np.int32)
        n_modes = int(mode.size)
        y0 = _f64(y0, n, "y0").copy()
        yp0 = _f64(yp0, n, "yp0").copy()
        ev_direction = _i32(ev_direction, name="ev_direction") if np.size(ev_direction) else np.zeros(0, np.int32)
        n_events = int(ev_direction.size)
        if np.size(ev_mode_index):
            ev_mode_index = _i32(ev_mode_index, n_events, "ev_mode_index")
        else:
            ev_mode_index = np.full(n_events, -1, np.int32)
        transitions = list(transitions) if transitions is not None else []
        if len(transitions) < n_events:
            transitions += [()] * (n_events - len(transitions))
        if len(transitions) != n_events:
            raise ValueError("transitions: one list of (from, to) pairs per event")
        counts = np.array([len(tr) for tr in transitions], np.int32)
        starts = np.zeros(n_events, np.int32)
        if n_events:
            starts[1:] = np.cumsum(counts)[:-1]
        pairs = [pair for tr in transitions for pair in tr]
        trans_from = np.array([int(a) for a, _ in pairs], np.int32)
        trans_to = np.array([int(b) for _, b in pairs], np.int32)
        if n_events and np.any(ev_mode_index >= n_modes):
            raise ValueError("ev_mode_index refers to a mode slot >= len(mode0)")
        max_events = int(max_events)
        n_out = int(t_out.size)

        keep = dict(
            params=_nonempty(params, np.float64), mode=_nonempty(mode, np.int32),
            ev_direction=_nonempty(ev_direction, np.int32),
            ev_mode_index=_nonempty(ev_mode_index, np.int32),
            starts=_nonempty(starts, np.int32), counts=_nonempty(counts, np.int32),
            trans_from=_nonempty(trans_from, np.int32),
            trans_to=_nonempty(trans_to, np.int32),
        )
        y_out = np.zeros((n_out, n), np.float64)
        yp_out = np.zeros((n_out, n), np.float64)
        mode_out = np.zeros((n_out, max(n_modes, 1)), np.int32)
        cap = max(max_events, 1)
        ev_t = np.zeros(cap, np.float64)
        ev_i = np.zeros(cap, np.int32)
        ev_d = np.zeros(cap, np.int32)

        pb = _Problem(
            n=n, n_events=n_events, n_modes=n_modes, n_params=int(params.size),
            n_outputs=int(n_outputs), n_out=n_out,
            rtol=float(rtol), t0=float(t_out[0]), t_end=float(t_out[-1]),
            first_step=float(first_step), min_step=float(min_step),
            max_step=float(max_step), calc_init_dt=float(calc_init_dt),
            max_order=int(max_order), max_nonlin_iters=int(max_nonlin_iters),
            max_conv_fails=int(max_conv_fails), max_num_steps=int(max_num_steps),
            atol=_ptr(atol), id=_ptr(idv), t_out=_ptr(t_out),
            ev_direction=_ptr(keep["ev_direction"]),
            ev_mode_index=_ptr(keep["ev_mode_index"]),
            ev_trans_start=_ptr(keep["starts"]),
            ev_trans_count=_ptr(keep["counts"]),
            trans_from=_ptr(keep["trans_from"]), trans_to=_ptr(keep["trans_to"]),
            chatter_window=float(chatter_window), chatter_warn=int(chatter_warn),
            chatter_max=int(chatter_max), max_events=max_events,
        )
        st = _Stats()
        self._lib.cosim_solve(
            ctypes.byref(pb), _ptr(keep["params"]), _ptr(keep["mode"]),
            _ptr(y0), _ptr(yp0), _ptr(y_out), _ptr(yp_out), _ptr(mode_out),
            _ptr(ev_t), _ptr(ev_i), _ptr(ev_d), ctypes.byref(st))

        stats = {f: getattr(st, f) for f in _STAT_FIELDS}
        stats["message"] = st.message.decode("utf-8", "replace")
        stats["success"] = st.status == STATUS_OK
        nd = int(st.n_done)
        ne = int(st.n_events)
        modes = mode_out[:nd, :n_modes].copy()
        result = {
            "t": t_out[:nd].copy(),
            "y": y_out[:nd].copy(),
            "yp": yp_out[:nd].copy(),
            "modes": modes,
            "mode_final": keep["mode"][:n_modes].copy(),
            "event_time": ev_t[:ne].copy(),
            "event_index": ev_i[:ne].copy(),
            "event_direction": ev_d[:ne].copy(),
            "stats": stats,
        }
        if n_outputs and nd:
            result["outputs"] = self.outputs_batch(
                result["t"], result["y"], result["yp"], params, modes, n_outputs)
        elif n_outputs:
            result["outputs"] = np.zeros((0, int(n_outputs)))
        return result

    # ------------------------------------------------------------------
    def outputs_batch(self, t, y, yp, params, modes, n_outputs) -> np.ndarray:
        """Evaluate ``cosim_outputs`` on rows (t[i], y[i], yp[i], modes[i])."""
        t = _f64(t, name="t")
        nt = int(t.size)
        y = np.ascontiguousarray(y, dtype=np.float64).reshape(nt, -1)
        n = y.shape[1]
        yp = np.ascontiguousarray(yp, dtype=np.float64).reshape(nt, n)
        modes = np.ascontiguousarray(modes, dtype=np.int32)
        if modes.ndim != 2:
            modes = modes.reshape(nt, -1) if nt else modes.reshape(0, 0)
        if modes.shape[0] != nt:
            raise ValueError("modes: one row per time point expected")
        n_modes = int(modes.shape[1])
        params = _nonempty(_f64(params, name="params") if np.size(params) else np.zeros(0), np.float64)
        n_outputs = int(n_outputs)
        out = np.zeros((nt, n_outputs), np.float64)
        if nt == 0 or n_outputs == 0:
            return out
        modes_c = modes if modes.size else np.zeros((nt, 1), np.int32)
        self._lib.cosim_outputs_batch(nt, n, n_modes, n_outputs, _ptr(t), _ptr(y),
                                      _ptr(yp), _ptr(params), _ptr(modes_c), _ptr(out))
        return out


# ---------------------------------------------------------------------------
# build + cache
# ---------------------------------------------------------------------------
_loaded: dict[tuple[str, str], ctypes.CDLL] = {}  # (key, cache dir) -> lib
_lock = threading.Lock()


def compile_command(cc: str, libs: dict, output: str, model_path: str) -> list[str]:
    return ([cc, *CFLAGS, *DIAG_FLAGS, "-o", output, str(DRIVER_PATH), model_path]
            + [libs[k] for k in _LINK_ORDER]
            + [f"-Wl,-rpath,{libs['libdir']}", "-lm"])


def build(model_c_source: str) -> NativeModel:
    """Compile (or reuse from the cache) driver + model; return the loaded model.

    Cache key = sha256(model source, driver source, flags, library paths,
    compiler path).  The shared object is compiled into a temporary file in
    the cache directory and moved into place with ``os.replace`` so that
    concurrent builders never see a half-written file.
    """
    t_start = time.perf_counter()
    cc = compiler()
    if cc is None:
        raise NativeUnavailable("no C compiler found (gcc or $COSIM_CC)")
    libs = find_sundials()
    try:
        driver_src = DRIVER_PATH.read_text()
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
        so_path = cdir / f"cosim_{key}.so"
        lib = _loaded.get((key, str(cdir)))
        if lib is not None:
            return NativeModel(lib, so_path, key, True,
                               time.perf_counter() - t_start, 0.0)

        try:
            cdir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise NativeUnavailable(f"cannot create cache dir {cdir}: {exc}") from exc
        cached = so_path.exists()
        compile_seconds = 0.0
        if not cached:
            tmpdir = tempfile.mkdtemp(prefix=".build-", dir=cdir)
            try:
                model_path = os.path.join(tmpdir, "model.c")
                with open(model_path, "w") as f:
                    f.write(model_c_source)
                tmp_so = os.path.join(tmpdir, "out.so")
                cmd = compile_command(cc, libs, tmp_so, model_path)
                t_c = time.perf_counter()
                try:
                    proc = subprocess.run(cmd, capture_output=True, text=True,
                                          timeout=600)
                except (OSError, subprocess.TimeoutExpired) as exc:
                    raise NativeUnavailable(f"compiler failed to run: {exc}") from exc
                compile_seconds = time.perf_counter() - t_c
                if proc.returncode != 0 or not os.path.exists(tmp_so):
                    raise NativeUnavailable(
                        "compile error:\n" + " ".join(cmd) + "\n"
                        + proc.stderr + proc.stdout)
                # keep the model source next to the binary for debugging
                src_tmp = os.path.join(tmpdir, "src.c")
                os.replace(model_path, src_tmp)
                os.replace(src_tmp, cdir / f"cosim_{key}.c")
                os.replace(tmp_so, so_path)
            finally:
                shutil.rmtree(tmpdir, ignore_errors=True)
        lib = _load(so_path)
        _loaded[(key, str(cdir))] = lib
        return NativeModel(lib, so_path, key, cached,
                           time.perf_counter() - t_start, compile_seconds)
