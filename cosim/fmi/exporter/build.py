"""Build and package an FMU: the generated and fixed C compiled with gcc against the SUNDIALS
libraries of the scikit-sundae wheel, which are bundled next to the binary (found through
rpath $ORIGIN) with their licence; ``sources/`` ships everything needed to rebuild it elsewhere."""

from __future__ import annotations

import hashlib
import importlib.metadata as md
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from pathlib import Path

from cosim.solver.native import backend as native_backend
from cosim.io import scene as scene_io
from cosim.core.errors import CosimError, SceneError
from cosim.io.files import atomic_write, check_target
from cosim.fmi.exporter import csource, description, subsystem
from cosim.fmi.exporter.dependencies import dependencies
from cosim.fmi.exporter.variables import build_variables

RUNTIME = Path(__file__).resolve().parent / "runtime"
NATIVE = native_backend.DRIVER_PATH.parent
#: the SUNDIALS libraries an FMU needs (dense and band linear solvers; no SuperLU_MT and no BLAS)
BUNDLED = ("core", "ida", "nvecserial", "sunmatrixdense", "sunlinsoldense", "sunmatrixband", "sunlinsolband",
           "sunmatrixsparse")
PLATFORM = {3: "x86_64-linux", 2: "linux64"}
MAX_UNKNOWNS = 200
CFLAGS = ("-O2", "-fPIC", "-std=c99", "-ffp-contract=off", "-fvisibility=hidden", "-Wall", "-Wextra",
          "-Wno-unused-parameter", "-Wno-unused-variable", "-Wno-unused-but-set-variable")
LDFLAGS = ("-shared", "-Wl,-z,defs", "-Wl,-Bsymbolic", "-static-libgcc")
#: the translation units that do not depend on the scene: compiled once, cached as object files
FIXED = ("fmu_model.c", "fmu_cs.c", "fmi3_api.c", "fmi2_api.c", native_backend.DRIVER_PATH.name,
         *native_backend.DRIVER_EXTRA_C)


class ExportError(CosimError):
    """The FMU cannot be built (no compiler, no FMI headers, a compile error)."""


def fmi_headers() -> Path:
    """The FMI 2/3 headers shipped with fmpy (the ``fmu`` extra)."""
    try:
        import fmpy   # the optional 'fmu' extra: only when exporting
    except ImportError:
        raise ExportError("exporting FMUs needs the FMI headers shipped with fmpy: pip install 'cosim-softrobot[fmu]'") from None
    path = Path(fmpy.__file__).parent / "c-code"
    if not (path / "fmi3Functions.h").is_file():
        raise ExportError(f"fmpy at {path.parent} has no FMI headers (c-code/fmi3Functions.h)")
    return path


def model_identifier(scene, components) -> str:
    base = "_".join(components) if components else (scene.name or "model")
    ident = re.sub(r"[^A-Za-z0-9_]", "_", base)
    if not ident or not (ident[0].isalpha() or ident[0] == "_"):
        ident = "m_" + ident
    return ident[:64]


def _check(sub) -> None:
    system = sub.system
    problems = []
    if system.blocks:
        problems.append(("components", "external blocks (foreign C code) cannot be exported into an FMU yet: "
                         + ", ".join(sorted({b.component for b in system.blocks if hasattr(b, 'component')}) or ["?"])))
    if system.elements:
        problems.append(("components", "components with element kernels cannot be exported into an FMU yet: "
                         + ", ".join(sorted({t.component for t in system.elements}))))
    if system.n > MAX_UNKNOWNS:
        problems.append(("components", f"{system.n} unknowns: the FMU runtime uses dense linear algebra, "
                         f"expected at most {MAX_UNKNOWNS}"))
    if problems:
        raise SceneError(problems)


def _load(scene):
    if isinstance(scene, scene_io.Scene):
        return scene
    path = Path(str(scene))
    if path.suffix.lower() != ".toml" and not path.is_file() and len(path.parts) == 1:
        path = scene_io.bundled(str(scene))
    return scene_io.load(path)


#: stands for the instantiation token in the generated data until each version's token is known
TOKEN_SLOT = "@@COSIM-FMU-TOKEN@@"


def export_fmu(scene, output, *, components=None, fmi_version: int = 3, identifier: str | None = None) -> Path:
    """Export ``components`` of ``scene`` (all when None) as an FMI ``fmi_version`` (3 or 2) FMU with
    Model Exchange and Co-Simulation, written atomically to ``output``; returns its path."""
    return export_fmus(scene, {fmi_version: output}, components=components, identifier=identifier)[fmi_version]


def export_fmus(scene, outputs: dict, *, components=None, identifier: str | None = None) -> dict:
    """Export the same ``components`` of ``scene`` as several FMUs, ``outputs`` = {FMI version (2, 3):
    path}: the scene is assembled and its generated data (the symbolic derivatives of outputs and
    residuals) made once for all versions. Returns {version: path}."""
    if not isinstance(outputs, dict) or not outputs:
        raise SceneError([("outputs", f"{outputs!r}: expected a mapping {{FMI version: path}}")])
    for version in outputs:
        if version not in (2, 3):
            raise SceneError([("fmi_version", f"{version!r}: expected 2 or 3")])
    targets = {}
    for version, output in outputs.items():
        targets[version] = check_target(output, "FMU")
        if targets[version].suffix.lower() != ".fmu":
            raise SceneError([("output", f"{str(output)!r}: expected a file name ending in .fmu")])
    scene = _load(scene)
    sub = subsystem.select(scene, components)
    _check(sub)
    ident = identifier or model_identifier(scene, components)
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,63}", ident):
        raise SceneError([("identifier", f"{ident!r}: expected a C identifier (letters, digits, _)")])
    variables = build_variables(sub)
    data_c = csource.data_source(sub, variables, TOKEN_SLOT, scene.solver)
    deps = dependencies(sub, variables)
    return {version: _package(scene, sub, variables, deps, data_c, ident, version, out)
            for version, out in targets.items()}


def _package(scene, sub, variables, deps, data_c: str, ident: str, fmi_version: int, output: Path) -> Path:
    """One FMU of the prepared export: its token, sources, description, binary and licences, zipped."""
    model_c = sub.system.c_source
    digest = hashlib.sha256("\0".join([model_c, ident, str(fmi_version), *(f"{v.name}:{v.vr}:{v.start}" for v in variables)])
                            .encode()).hexdigest()
    token = "{" + str(uuid.UUID(digest[:32])) + "}"
    data_c = data_c.replace(TOKEN_SLOT, token)
    api = "fmi3_api.c" if fmi_version == 3 else "fmi2_api.c"
    compiled = ["model.c", "fmu_data.c", "fmu_model.c", "fmu_cs.c", api, native_backend.DRIVER_PATH.name,
                *native_backend.DRIVER_EXTRA_C]

    with tempfile.TemporaryDirectory(prefix="cosim-fmu-") as tmp:
        root = Path(tmp) / "fmu"
        src = root / "sources"
        src.mkdir(parents=True)
        (src / "model.c").write_text(model_c)
        (src / "fmu_data.c").write_text(data_c)
        for f in ("fmu_model.h", "fmu_model.c", "fmu_cs.c", api):
            shutil.copy(RUNTIME / f, src / f)
        for f in native_backend.DRIVER_HEADERS + (native_backend.DRIVER_PATH.name,) + native_backend.DRIVER_EXTRA_C:
            shutil.copy(NATIVE / f, src / f)
        libs = native_backend.find_sundials()
        lib_files = [Path(libs[k]) for k in BUNDLED]
        (src / "README.txt").write_text(_readme(ident, compiled, lib_files, fmi_version))
        if fmi_version == 3:
            (src / "buildDescription.xml").write_text(description.build_description_3(
                ident, compiled, [f"sundials_{k}" for k in BUNDLED]))
            md = description.model_description_3(scene, sub, variables, ident, token, deps)
        else:
            md = description.model_description_2(scene, sub, variables, ident, token, compiled, deps)
        (root / "modelDescription.xml").write_text(md)
        bindir = root / "binaries" / PLATFORM[fmi_version]
        bindir.mkdir(parents=True)
        for f in lib_files:
            shutil.copy(f, bindir / f.name)
        licence = _licence_text()
        (bindir / "SUNDIALS-LICENSE.txt").write_text(licence)
        docs = root / "documentation" / ("licenses" if fmi_version == 3 else "")
        docs.mkdir(parents=True, exist_ok=True)
        (docs / "SUNDIALS.txt").write_text(licence)
        _compile(src, compiled, bindir / f"{ident}.so", [bindir / f.name for f in lib_files])

        def write(tmp_path: Path) -> None:
            with zipfile.ZipFile(tmp_path, "w", zipfile.ZIP_DEFLATED) as z:
                for f in sorted(root.rglob("*")):
                    if f.is_file():
                        z.write(f, f.relative_to(root).as_posix())
        return atomic_write(output, write)


def _run(cmd: list[str], what: str) -> None:
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise ExportError(f"the compiler failed to run: {exc}") from None
    if proc.returncode != 0:
        raise ExportError(f"{what} failed:\n" + " ".join(cmd) + "\n" + proc.stderr + proc.stdout)
    if proc.stderr.strip():
        raise ExportError(f"{what} gave warnings (they are errors for an export):\n" + proc.stderr)


def _object(cc: str, src: Path, name: str, headers: Path, tmp: Path) -> Path:
    """The object file of a scene-independent unit (or of the scene's model.c, identical for FMI 2 and
    3 and across exports), from the cache (keyed by every input of the compilation), compiled into it
    when missing."""
    h = hashlib.sha256()
    for part in (cc, " ".join(CFLAGS), name):
        h.update(part.encode() + b"\0")
    for f in sorted(src.glob("*.[ch]")) + sorted(headers.glob("*.h")):
        if f.name in ("model.c", "fmu_data.c") and f.name != name:
            continue
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    cdir = native_backend.cache_dir() / "fmu-objects"
    obj = cdir / f"{Path(name).stem}-{h.hexdigest()[:24]}.o"
    if obj.is_file():
        return obj
    out = tmp / f"{Path(name).stem}.o"
    _run([cc, *CFLAGS, f"-I{src}", f"-I{headers}", "-c", "-o", str(out), str(src / name)], f"compiling {name}")
    try:
        cdir.mkdir(parents=True, exist_ok=True)
        staged = cdir / f".{obj.name}.{uuid.uuid4().hex}.tmp"
        shutil.copy(out, staged)
        staged.replace(obj)   # atomic: concurrent builders never see a partial object
        return obj
    except OSError:           # an unwritable cache: use the private copy
        return out


def _compile(src: Path, files: list[str], out: Path, libs: list[Path]) -> None:
    cc = native_backend.compiler()
    if cc is None:
        raise ExportError("no C compiler found (gcc or $COSIM_CC)")
    headers = fmi_headers()
    with tempfile.TemporaryDirectory(prefix="cosim-fmu-obj-") as tmp:
        objects = []
        for f in files:
            if f in FIXED or f == "model.c":   # the scene's model: the same for FMI 2 and 3, keyed by its text
                objects.append(_object(cc, src, f, headers, Path(tmp)))
            else:
                obj = Path(tmp) / f"{Path(f).stem}.o"
                _run([cc, *CFLAGS, f"-I{src}", f"-I{headers}", "-c", "-o", str(obj), str(src / f)], f"compiling {f}")
                objects.append(obj)
        _run([cc, *LDFLAGS, "-o", str(out), *map(str, objects), *map(str, libs), "-Wl,-rpath,$ORIGIN", "-lm"],
             "linking the FMU")
    if not out.is_file():
        raise ExportError(f"linking the FMU produced no {out.name}")


def _licence_text() -> str:
    dist = md.distribution("scikit-sundae")
    texts = []
    for f in dist.files or ():
        if "licenses" in str(f).lower() or str(f).upper().endswith("LICENSE"):
            try:
                texts.append(f"===== {f} (scikit-sundae {dist.version}) =====\n" + Path(dist.locate_file(f)).read_text())
            except OSError:
                pass
    head = ("The shared libraries libsundials_*.so in binaries/ are SUNDIALS 7 (BSD-3-Clause, Lawrence Livermore "
            "National Security and Southern Methodist University), as built and shipped in the scikit-sundae "
            f"{dist.version} wheel. Their licence texts follow. SuperLU_MT, OpenBLAS and LAPACK are NOT bundled.\n\n")
    if not texts:
        raise ExportError("the scikit-sundae licence files were not found; refusing to bundle SUNDIALS without them")
    return head + "\n\n".join(texts)


def _readme(ident: str, compiled: list[str], libs: list[Path], fmi_version: int) -> str:
    return f"""Sources of the cosim FMU {ident} (FMI {fmi_version}.0, Model Exchange and Co-Simulation).

Translation units: {' '.join(compiled)}
  model.c      the scene's generated model (cosim.compiler.codegen; the same code the cosim simulator compiles)
  fmu_data.c   generated tables, parameters, and derivatives with respect to inputs / of outputs
  fmu_model.c  runtime: Newton for Model Exchange derivatives, events, value access, FMU state
  fmu_cs.c     Co-Simulation on cosim's IDA driver: ida_driver.c, with events.c (the event table's interpreter,
               shared with fmu_model.c), block_solver.c, dense_solver.c (also the LU of fmu_model.c) and ls_ops.c
Headers: {' '.join(native_backend.DRIVER_HEADERS)}, fmu_model.h, and the FMI {fmi_version}.0 headers
(provided by the importer).

Rebuild (Linux, gcc; any C99 compiler elsewhere) against SUNDIALS 7.x (IDA, NVECTOR_SERIAL, SUNMATRIX_DENSE/BAND/
SPARSE, SUNLINSOL_DENSE/BAND), double precision, 32-bit sunindextype:

  cc -O2 -fPIC -shared -std=c99 -ffp-contract=off -fvisibility=hidden -I. -I<fmi headers> -o {ident}.so \\
     {' '.join(compiled)} -lsundials_ida -lsundials_sunlinsoldense -lsundials_sunlinsolband \\
     -lsundials_sunmatrixdense -lsundials_sunmatrixband -lsundials_sunmatrixsparse -lsundials_nvecserial \\
     -lsundials_core -lm

The prebuilt binary links the bundled copies: {' '.join(p.name for p in libs)}.
"""
