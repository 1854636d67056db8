"""Build and run the C importer host.c (FMI 2 and 3, Model Exchange on SUNDIALS CVode, Co-Simulation)
on an exported FMU: ``compile_host(folder)`` gives the executable, ``run_host(...)`` the rows it
prints ((time, values...) at every output point and around every event) as an array."""

from __future__ import annotations

import glob
import subprocess
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from cosim.fmi.exporter.build import fmi_headers
from cosim.solver.native import backend as native_backend

HERE = Path(__file__).resolve().parent
CVODE = ("cvode", "nvecserial", "sunmatrixdense", "sunlinsoldense", "core")


def cvode_libraries() -> list[str]:
    """The CVode libraries of the scikit-sundae wheel (next to IDA's)."""
    libdir = native_backend.find_sundials()["libdir"]
    found = []
    for name in CVODE:
        hits = sorted(glob.glob(str(Path(libdir) / f"libsundials_{name}-*.so*")))
        if not hits:
            raise FileNotFoundError(f"libsundials_{name} not found in {libdir}")
        found.append(hits[0])
    return found


def compile_host(folder: Path) -> Path:
    exe = Path(folder) / "host"
    libs = cvode_libraries()
    cmd = [native_backend.compiler(), "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers()}", "-o",
           str(exe), str(HERE / "host.c"), *libs, f"-Wl,-rpath,{Path(libs[0]).parent}", "-ldl", "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


def run_host(host, path, mode, stop, step, names, *, rtol=1e-6, inp=None, folder=None, timeout=300,
             binary=None) -> np.ndarray:
    """Rows of the host on the FMU at ``path`` (``mode`` 'me' or 'cs'), columns time and ``names``;
    ``inp`` = (input name, [(t, value), ...]); ``binary`` another build of the FMU's library."""
    from fmpy import read_model_description   # deferred: the optional fmu extra
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    version = md.fmiVersion[0]
    folder = Path(folder or tempfile.mkdtemp(prefix="fmu-host-"))
    with zipfile.ZipFile(path) as z:
        z.extractall(folder)
    ident = (md.coSimulation or md.modelExchange).modelIdentifier
    so = binary or folder / "binaries" / ("x86_64-linux" if version == "3" else "linux64") / f"{ident}.so"
    cmd = [str(host), str(so), md.guid, version, mode, repr(float(stop)), repr(float(step)), repr(float(rtol)),
           str(md.numberOfContinuousStates), str(md.numberOfEventIndicators)] + [str(vr[n]) for n in names]
    if inp:
        name, table = inp
        cmd += ["--input", str(vr[name])] + [repr(float(x)) for row in table for x in row]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if out.returncode != 0:
        raise RuntimeError(f"host {mode} on {Path(path).name} failed:\n{out.stderr[-2000:]}")
    return np.loadtxt(out.stdout.splitlines(), delimiter=",", ndmin=2)
