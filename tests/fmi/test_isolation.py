"""FMU isolation (cosim/fmi/importer/worker.py + isolation.c): an FMU not exported by cosim runs in a
worker process. Hostile FMUs built here from tests/fmus/hostile.c (Van der Pol with one fault
compiled in) must end ``cosim run`` with a message naming the FMU and the FMI call, exit 3 (130 on
SIGINT), no traceback, every row computed before the fault in OUT.partial.nc (bitwise the rows of
the same scene with the well-behaved FMU) and no cosim-fmu-* folder left in TMPDIR. Isolated and
inline runs of the well-behaved test FMUs are bitwise equal on both backends.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="FMU support is the optional extra .[fmu] (fmpy is not installed)")
xr = pytest.importorskip("xarray")

from cosim.fmi.importer.component import FmuComponent, FmuParams  # noqa: E402
from cosim.io import scene as scene_io  # noqa: E402
from cosim.solver.simulate import run  # noqa: E402
from test_fmu_import import fmu, scene  # noqa: E402  (tests/fmi/test_fmu_import.py)

from fmus import build as fmu_build  # noqa: E402  (tests/fmus/build.py)

AFTER = 300   # derivative calls (steps, for Co-Simulation) before a mid-run fault strikes
#: kind: (hostile.c's HOSTILE, the FMI call the message must name, mid-run)
FAULTS = {"abort_in_instantiate": (1, "fmi3InstantiateModelExchange", False),
          "null_write_in_instantiate": (2, "fmi3InstantiateModelExchange", False),
          "null_write_mid_run": (3, "fmi3GetContinuousStateDerivatives", True),
          "exit0_mid_run": (4, "fmi3GetContinuousStateDerivatives", True),
          "endless_loop_in_derivatives": (5, "fmi3GetContinuousStateDerivatives", True),
          "sleep_in_derivatives": (6, "fmi3GetContinuousStateDerivatives", True)}
SCENE = """[components.vdp]
type = "fmu"
params = {{ path = "{path}"{extra} }}
[experiment]
duration = 20.0
output_interval = 0.01
"""


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    out = {name: fmu_build.build("hostile", 3, d, identifier=f"hostile{k}", defines={"HOSTILE": k, "AFTER": AFTER})
           for name, (k, _, _) in FAULTS.items()}
    out["loop_in_dostep"] = fmu_build.build("hostile", 2, d, identifier="hostilecs", defines={"HOSTILE": 5, "AFTER": 20})
    good = fmu_build.build("vanderpol", 3, d)
    out["good"] = good
    trunc = d / "truncated.fmu"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(trunc, "w") as z:
        for info in src.infolist():
            data = src.read(info)
            z.writestr(info, data[:len(data) // 3] if info.filename.endswith(".so") else data)
    out["truncated"] = trunc
    return out


def _cli(tmp_path, fmu_path, extra="", args=(), interrupt_after=None):
    """``cosim run`` on a one-FMU scene with TMPDIR in tmp_path: (exit code, stderr, TMPDIR)."""
    tmpdir = tmp_path / "tmpdir"
    tmpdir.mkdir()
    (tmp_path / "s.toml").write_text(SCENE.format(path=fmu_path, extra=extra))
    env = {**os.environ, "TMPDIR": str(tmpdir)}
    cmd = [sys.executable, "-m", "cosim", "run", "s.toml", "-o", "r.nc", "--no-plot", *args]
    # Ctrl-C restored in the child: a shell's background job (CI started with `&`) inherits SIGINT
    # ignored, and cosim keeps an ignored SIGINT ignored on purpose
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    try:
        if interrupt_after is not None:
            assert _wait_for(lambda: _solving(tmp_path), 300)
            time.sleep(interrupt_after)
            proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:   # never leave a hung run behind a failed test
            proc.kill()
            proc.wait()
    return proc.returncode, err, tmpdir


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _solving(folder: Path) -> bool:
    """The run writes its rows (its temporary results file, .r.nc.*, exists): the worker is set up."""
    return any(p.name.startswith(("r.nc", ".r.nc")) for p in folder.iterdir())


def _workers(pid: int) -> list[int]:
    """The worker processes of cosim process pid."""
    out = []
    for p in Path("/proc").iterdir():
        try:
            if p.name.isdigit() and int((p / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                if b"cosim.fmi.importer.worker" in (p / "cmdline").read_bytes():
                    out.append(int(p.name))
        except (OSError, IndexError, ValueError):
            continue
    return out


def _wait_for(cond, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


@pytest.fixture(scope="module")
def clean_rows(built, tmp_path_factory):
    """The same scene's rows with the well-behaved FMU, inline (the hostile ones compute exactly
    these before their fault)."""
    toml = tmp_path_factory.mktemp("clean") / "s.toml"
    toml.write_text(SCENE.format(path=built["good"], extra=', isolation = "inline"'))
    r = run(scene_io.load(toml))
    return r.time, {v.name: v.data for v in r.variables}


def _check_partial(tmp_path, clean_rows):
    t_clean, clean = clean_rows
    with xr.open_dataset(tmp_path / "r.partial.nc") as ds:
        t = ds["time"].values
        assert 0 < len(t) < len(t_clean)
        np.testing.assert_array_equal(t, t_clean[:len(t)])
        for name in ("vdp.x1", "vdp.x2", "vdp.y"):
            np.testing.assert_array_equal(ds[name].values, clean[name][:len(t)])
    assert not (tmp_path / "r.nc").exists()


@pytest.mark.parametrize("kind", ["truncated", *[k for k in FAULTS if not FAULTS[k][2]]])
def test_a_fault_before_the_run_exits_3_naming_the_fmu_and_the_call(built, tmp_path, kind):
    rc, err, tmpdir = _cli(tmp_path, built[kind])
    call = "loading the FMU's binary (dlopen)" if kind == "truncated" else FAULTS[kind][1]
    signame = {"truncated": "SIGBUS", "abort_in_instantiate": "SIGABRT", "null_write_in_instantiate": "SIGSEGV"}[kind]
    assert rc == 3, err
    assert "Traceback" not in err
    assert f"FMU 'vdp' ({Path(built[kind]).name}) crashed ({signame}" in err and f"in {call}" in err
    assert list(tmpdir.iterdir()) == []


@pytest.mark.parametrize("kind", ["null_write_mid_run", "exit0_mid_run", "endless_loop_in_derivatives",
                                  "sleep_in_derivatives"])
def test_a_fault_mid_run_keeps_the_rows_computed_before_it(built, tmp_path, clean_rows, kind):
    hung = kind in ("endless_loop_in_derivatives", "sleep_in_derivatives")
    rc, err, tmpdir = _cli(tmp_path, built[kind], ', isolation = "process"', ["--max-wall", "8"] if hung else [])
    assert rc == 3, err
    assert "Traceback" not in err
    what = {"null_write_mid_run": "crashed (SIGSEGV, signal 11)", "exit0_mid_run": "exited (status 0)"}.get(
        kind, "was killed at the wall-clock limit (--max-wall)")
    assert f"FMU 'vdp' ({Path(built[kind]).name}) {what} in fmi3GetContinuousStateDerivatives (residual, t = " in err
    assert "partial results written to" in err
    _check_partial(tmp_path, clean_rows)
    assert list(tmpdir.iterdir()) == []


def test_sigint_stops_a_hung_call_with_exit_130(built, tmp_path, clean_rows):
    rc, err, tmpdir = _cli(tmp_path, built["sleep_in_derivatives"], interrupt_after=2.0)
    assert rc == 130, err
    assert "Traceback" not in err
    assert "was killed: interrupted (SIGINT/SIGTERM) in fmi3GetContinuousStateDerivatives" in err
    _check_partial(tmp_path, clean_rows)
    assert list(tmpdir.iterdir()) == []


def test_a_hung_cosimulation_step_is_stopped_by_max_wall(built, tmp_path):
    rc, err, tmpdir = _cli(tmp_path, built["loop_in_dostep"], ', interface = "CoSimulation", communication_step = 0.01',
                           ["--max-wall", "8"])
    assert rc == 3, err
    assert "Traceback" not in err
    assert "was killed at the wall-clock limit (--max-wall) in fmi2DoStep" in err
    with xr.open_dataset(tmp_path / "r.partial.nc") as ds:   # 20 steps of 0.01 s were done
        assert 0.1 < float(ds["time"].values[-1]) < 0.25
    assert list(tmpdir.iterdir()) == []


def test_the_worker_dies_with_its_parent_and_removes_the_folder(built, tmp_path):
    tmpdir = tmp_path / "tmpdir"
    tmpdir.mkdir()
    (tmp_path / "s.toml").write_text(SCENE.format(path=built["sleep_in_derivatives"], extra=""))
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "run", "s.toml", "-o", "r.nc", "--no-plot"], cwd=tmp_path,
                            env={**os.environ, "TMPDIR": str(tmpdir)}, stderr=subprocess.DEVNULL)
    assert _wait_for(lambda: _solving(tmp_path), 300)
    worker = _workers(proc.pid)[0]
    assert [p.name.startswith("cosim-fmu-") for p in tmpdir.iterdir()] == [True]
    time.sleep(2.0)   # into the sleep(1000)
    proc.kill()
    proc.wait()
    assert _wait_for(lambda: not Path(f"/proc/{worker}").exists() or
                     "Z" in Path(f"/proc/{worker}/stat").read_text().rsplit(")", 1)[1].split()[0], 30)
    assert _wait_for(lambda: list(tmpdir.iterdir()) == [], 30)


CASES = [("vanderpol", 3, "ModelExchange"), ("vanderpol", 2, "ModelExchange"), ("bouncing", 3, "ModelExchange"),
         ("bouncing", 2, "CoSimulation"), ("stair", 3, "ModelExchange"), ("linear", 3, "CoSimulation")]


@pytest.mark.parametrize("backend", ["native", "reference"])
@pytest.mark.parametrize("model,version,interface", CASES)
def test_isolated_and_inline_runs_are_bitwise_equal(tmp_path, backend, model, version, interface):
    path = fmu_build.build(model, version, tmp_path)
    extra = {"communication_step": 0.01} if interface == "CoSimulation" else {}
    runs = [run(scene([fmu("m", path, params={"isolation": iso, "interface": interface, **extra})], duration=2.0,
                      interval=0.01, rtol=1e-8), backend=backend) for iso in ("inline", "process")]
    a, b = runs
    assert len(a.time) == 201
    np.testing.assert_array_equal(a.time, b.time)
    np.testing.assert_array_equal(a.event_time, b.event_time)
    assert [v.name for v in a.variables] == [v.name for v in b.variables]
    for va, vb in zip(a.variables, b.variables):
        np.testing.assert_array_equal(va.data, vb.data)
    assert a.attrs["stats"]["steps"] == b.attrs["stats"]["steps"]


def test_isolation_defaults_to_a_worker_unless_cosim_exported_the_fmu(tmp_path, built):
    assert FmuComponent("a", FmuParams(path=str(built["good"]))).isolated()
    assert not FmuComponent("a", FmuParams(path=str(built["good"]), isolation="inline")).isolated()
    marked = tmp_path / "marked.fmu"   # the same FMU, its description saying cosim generated it
    with zipfile.ZipFile(built["good"]) as src, zipfile.ZipFile(marked, "w") as z:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                data = data.replace(b"<fmiModelDescription ", b'<fmiModelDescription generationTool="cosim 0.1.0" ', 1)
            z.writestr(info, data)
    assert not FmuComponent("a", FmuParams(path=str(marked))).isolated()
    assert FmuComponent("a", FmuParams(path=str(marked), isolation="process")).isolated()


def test_an_unknown_isolation_is_refused_with_its_key(tmp_path, built):
    rc, err, _ = _cli(tmp_path, built["good"], ', isolation = "sandbox"')
    assert rc == 2 and "Traceback" not in err
    assert "components.vdp.params.isolation: 'sandbox': expected one of 'auto', 'process', 'inline'" in err
