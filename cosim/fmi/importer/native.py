"""The C adapter (me_block.c): compiled once per source (cached beside the native models) and
handed an FMU instance, the addresses of its FMI functions and its value references; returns a
``cosim_block`` the native driver calls directly (cosim/solver/native/cosim_model.h)."""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from cosim.fmi.importer.archive import FmuError
from cosim.solver.blocks import _Block
from cosim.solver.native.backend import cache_dir, compiler

HERE = Path(__file__).parent
NATIVE = HERE.parent.parent / "solver" / "native"

# the order of the function table in me_block.c (FMI 3 name, FMI 2 name)
FUNCTIONS = (
    ("fmi3Reset", "fmi2Reset"), ("fmi3EnterInitializationMode", "fmi2EnterInitializationMode"),
    ("fmi3ExitInitializationMode", "fmi2ExitInitializationMode"), (None, "fmi2SetupExperiment"),
    ("fmi3SetFloat64", "fmi2SetReal"), ("fmi3GetFloat64", "fmi2GetReal"), ("fmi3SetInt32", "fmi2SetInteger"),
    ("fmi3SetBoolean", "fmi2SetBoolean"), ("fmi3SetTime", "fmi2SetTime"),
    ("fmi3SetContinuousStates", "fmi2SetContinuousStates"), ("fmi3GetContinuousStates", "fmi2GetContinuousStates"),
    ("fmi3GetContinuousStateDerivatives", "fmi2GetDerivatives"), ("fmi3GetEventIndicators", "fmi2GetEventIndicators"),
    ("fmi3EnterEventMode", "fmi2EnterEventMode"), ("fmi3UpdateDiscreteStates", "fmi2NewDiscreteStates"),
    ("fmi3EnterContinuousTimeMode", "fmi2EnterContinuousTimeMode"),
    ("fmi3GetDirectionalDerivative", "fmi2GetDirectionalDerivative"), ("fmi3DoStep", "fmi2DoStep"),
    (None, "fmi2GetBooleanStatus"),
)
_P, _I, _V = ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p

#: me_block.c's type codes, in order: FMI 3's numeric types and Boolean
TYPES = ("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Boolean")
#: FMI 2's getter and setter per type code (Integer for every integer type, Enumeration included)
_FMI2_TYPED = {0: "Real", 6: "Integer", 10: "Boolean"}


class Config(ctypes.Structure):
    _fields_ = [("version", _I), ("cs", _I), ("inst", _V), ("fn", _V * len(FUNCTIONS)),
                ("nx", _I), ("nout", _I), ("nalg", _I), ("nin", _I), ("nz", _I), ("has_dd", _I), ("max_iter", _I),
                ("vr_x", _P), ("vr_der", _P), ("vr_out", _P), ("vr_alg", _P), ("vr_res", _P), ("vr_in", _P),
                ("scale", _P),
                ("n_hold", _I), ("vr_hold", _P), ("hold", _P),
                ("n_preal", _I), ("vr_preal", _P), ("preal", _P),
                ("n_pint", _I), ("vr_pint", _P), ("pint", _P),
                ("n_pbool", _I), ("vr_pbool", _P), ("pbool", _P),
                ("tol_defined", _I), ("tol", ctypes.c_double), ("h", ctypes.c_double),
                ("mask", _P), ("typical", _P), ("out_names", _P),
                ("ntout", _I), ("ntin", _I), ("vr_tout", _P), ("vr_tin", _P),
                ("tout_type", _P), ("tout_disc", _P), ("tin_type", _P), ("tin_disc", _P),
                ("get_t", _V * len(TYPES)), ("set_t", _V * len(TYPES)),
                ("stop_defined", _I), ("t_stop", ctypes.c_double), ("time_row", _I), ("trace", _P)]


def typed_function(version: int, kind: str, code: int) -> str | None:
    """The FMI function that gets (kind "Get") or sets ("Set") a variable of type ``code``."""
    if version == 3:
        return f"fmi3{kind}{TYPES[code]}"
    name = _FMI2_TYPED.get(code)
    return f"fmi2{kind}{name}" if name else None


def fmi_include_dir() -> Path:
    """The FMI 2/3 headers shipped with fmpy (BSD-2; included, not copied)."""
    import fmpy   # a heavy optional dependency: only when an FMU is built
    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi3FunctionTypes.h").exists():
        raise FmuError(f"fmpy's FMI headers are missing from {d}")
    return d


def compiled(name: str, source: Path, headers: list[Path], includes: list[Path]) -> Path:
    """The shared library of ``source`` (built on first use, cached by the hash of its sources)."""
    cc = compiler()
    if cc is None:
        raise FmuError("the native FMU adapter needs a C compiler (gcc or $COSIM_CC)")
    key = hashlib.sha256(b"".join(p.read_bytes() for p in (source, *headers)) + cc.encode()).hexdigest()[:20]
    cdir = cache_dir()
    try:
        cdir.mkdir(parents=True, exist_ok=True)
        probe = cdir
    except OSError:
        probe = Path(tempfile.mkdtemp(prefix="cosim-fmu-"))
    so = probe / f"{name}_{key}.so"
    if not so.exists():
        fd, tmp = tempfile.mkstemp(prefix=f".{name}-", suffix=".so", dir=probe)
        os.close(fd)
        cmd = [cc, "-O2", "-fPIC", "-shared", "-std=c99", "-Wall", "-Wextra", "-ffp-contract=off",
               *[f"-I{d}" for d in includes], "-o", tmp, str(source), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if proc.returncode != 0:
            os.unlink(tmp)
            raise FmuError("cannot compile the native FMU adapter:\n" + " ".join(cmd) + "\n" + proc.stderr)
        os.replace(tmp, so)
    return so


@functools.lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """The compiled adapter me_block.c."""
    inc = fmi_include_dir()
    so = compiled("cosim_fmu_block", HERE / "me_block.c",
                  [NATIVE / "cosim_model.h", inc / "fmi2FunctionTypes.h", inc / "fmi3FunctionTypes.h"], [NATIVE, inc])
    lib = ctypes.CDLL(str(so))
    lib.cosim_fmu_sizeof_block.restype = ctypes.c_int
    if lib.cosim_fmu_sizeof_block() != ctypes.sizeof(_Block):
        raise FmuError("ABI mismatch between me_block.c's cosim_block and cosim.solver.blocks")
    lib.cosim_fmu_block_create.restype = ctypes.c_void_p
    lib.cosim_fmu_block_create.argtypes = [ctypes.POINTER(Config)]
    return lib


def function_address(dll, name: str | None) -> int:
    if name is None:
        return 0
    try:
        return ctypes.cast(getattr(dll, name), ctypes.c_void_p).value or 0
    except AttributeError:
        return 0


def call_names(version: int) -> list[str]:
    """The FMI function of each index me_block.c's trace writes (FUNCTIONS, then the typed getters
    and setters)."""
    names = [(n3 if version == 3 else n2) or "?" for n3, n2 in FUNCTIONS]
    for kind in ("Get", "Set"):
        names += [typed_function(version, kind, code) or "?" for code in range(len(TYPES))]
    return names


def create(layout, fmu, version: int, keep: dict, trace: int = 0) -> int:
    """A cosim_block for the instance ``fmu`` (fmpy object: .dll, .component) with ``layout``
    (cosim.fmi.importer.component.Layout); arrays are kept alive in ``keep``; ``trace``: the address
    of the word the index of each FMI call is written to (0: the block's own); returns its address."""
    lib = library()

    def u32(name, values):
        keep[name] = np.ascontiguousarray(values, dtype=np.uint32)
        return keep[name].ctypes.data

    def f64(name, values):
        keep[name] = np.ascontiguousarray(values, dtype=np.float64)
        return keep[name].ctypes.data

    def i32(name, values):
        keep[name] = np.ascontiguousarray(values, dtype=np.int32)
        return keep[name].ctypes.data

    cfg = Config()
    cfg.version, cfg.cs, cfg.inst = version, int(layout.cs), fmu.component
    for i, (n3, n2) in enumerate(FUNCTIONS):
        cfg.fn[i] = function_address(fmu.dll, n3 if version == 3 else n2)
    L = layout
    cfg.nx, cfg.nout, cfg.nalg, cfg.nin, cfg.nz = len(L.vr_x), len(L.vr_out), len(L.vr_alg), len(L.vr_in), L.nz
    cfg.has_dd, cfg.max_iter = int(L.has_dd), L.max_iter
    cfg.vr_x, cfg.vr_der, cfg.vr_out = u32("vx", L.vr_x), u32("vd", L.vr_der), u32("vo", L.vr_out)
    cfg.vr_alg, cfg.vr_res, cfg.vr_in = u32("va", L.vr_alg), u32("vr", L.vr_res), u32("vi", L.vr_in)
    cfg.scale = f64("scale", L.scale)
    cfg.n_hold, cfg.vr_hold, cfg.hold = len(L.hold_vr), u32("vh", L.hold_vr), f64("h", L.hold)
    cfg.n_preal, cfg.vr_preal, cfg.preal = len(L.real_vr), u32("vpr", L.real_vr), f64("pr", L.real)
    cfg.n_pint, cfg.vr_pint, cfg.pint = len(L.int_vr), u32("vpi", L.int_vr), i32("pi", L.ints)
    cfg.n_pbool, cfg.vr_pbool, cfg.pbool = len(L.bool_vr), u32("vpb", L.bool_vr), i32("pb", L.bools)
    cfg.tol_defined, cfg.tol, cfg.h = int(L.tolerance is not None), L.tolerance or 0.0, L.step
    cfg.mask, cfg.typical = i32("mask", L.mask), f64("typical", L.typical)
    keep["names"] = (ctypes.c_char_p * max(len(L.out_names), 1))(*[n.encode() for n in L.out_names])
    cfg.out_names = ctypes.addressof(keep["names"])
    cfg.ntout, cfg.ntin = len(L.vr_tout), len(L.vr_tin)
    cfg.vr_tout, cfg.vr_tin = u32("vto", L.vr_tout), u32("vti", L.vr_tin)
    cfg.tout_type, cfg.tout_disc = i32("tot", L.tout_type), i32("tod", L.tout_disc)
    cfg.tin_type, cfg.tin_disc = i32("tit", L.tin_type), i32("tid", L.tin_disc)
    for code in set(L.tout_type):
        cfg.get_t[code] = function_address(fmu.dll, typed_function(version, "Get", code))
    for code in set(L.tin_type):
        cfg.set_t[code] = function_address(fmu.dll, typed_function(version, "Set", code))
    cfg.stop_defined, cfg.t_stop = int(L.stop_time is not None), L.stop_time or 0.0
    cfg.time_row = int(L.time_row)
    cfg.trace = trace or None
    ptr = lib.cosim_fmu_block_create(ctypes.byref(cfg))
    if not ptr:
        missing = [n3 if version == 3 else n2 for n3, n2 in FUNCTIONS if (n3 if version == 3 else n2)
                   and not function_address(fmu.dll, n3 if version == 3 else n2)]
        raise FmuError("the native FMU adapter refused the FMU's layout"
                       + (f" (missing FMI functions: {', '.join(missing)})" if missing else ""))
    return ptr
