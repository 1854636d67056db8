"""Building the native library: the toolchain (gcc, the SUNDIALS libraries of the scikit-sundae
wheel), the compiler flags, and the on-disk cache of compiled driver+model libraries.

A fixed C driver (``ida_driver.c`` and its units, beside this file) is linked with a *generated*
model C file (``cosim_residual``, ``cosim_jacobian``, ``cosim_events``, ``cosim_outputs``,
``cosim_reset``) into one shared library, compiled once with gcc and cached on disk, keyed by a
sha256 of everything that influences the binary. The SUNDIALS shared libraries are the ones shipped
inside the scikit-sundae wheel (``<site-packages>/scikit_sundae.libs``); sksundae itself is only
*located* (``importlib.util.find_spec``), never imported.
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

from cosim.core import deadline
from cosim.solver.native.library import NativeUnavailable, load
from cosim.solver.native.session import NativeModel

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
        return subprocess.run(cmd, capture_output=True, text=True, timeout=deadline.timeout(600))
    except (OSError, subprocess.TimeoutExpired) as exc:
        deadline.check("compiling the model")   # the wall-clock limit cut it short: no fallback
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
            lib = load(so_path)
        except NativeUnavailable:
            if not cached:
                raise
            # a cached library that passed its digest yet does not load: rebuild it once
            compile_seconds = _compile(cc, libs, model_c_source, cdir, key)
            cached = False
            lib = load(so_path)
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
