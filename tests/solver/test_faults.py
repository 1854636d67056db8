"""Faults and interrupts: real signals during a streamed run, a corrupted compiled-model cache,
and output targets that must never be written (docs/guide.md: "What happens to bad input and faults")."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import xarray as xr

from cosim.solver.native import build as native_build
from cosim.cli import main
from cosim.io.files import TEMP_SUFFIX

LONG = ["run", "oscillator_benchmark", "--set", 'experiment.duration="20000 s"',
        "--set", 'experiment.output_interval="1 ms"', "--no-plot", "-o", "long.nc"]


def _interactive():
    # as started from a terminal: CI may start the suite with SIGINT ignored, which children inherit
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cosim(args, cwd):
    return subprocess.Popen([sys.executable, "-m", "cosim", *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_interactive)


def _wait_for_rows(folder: Path, timeout=60.0):
    """Until the temporary file of the streamed run has grown (the run is writing)."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        tmps = list(folder.glob(f".long.nc.*{TEMP_SUFFIX}"))
        if tmps and tmps[0].stat().st_size > 2_000_000:
            return
        time.sleep(0.05)
    raise AssertionError("the run never started writing")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_a_streamed_run_keeps_a_readable_partial_file(tmp_path, sig):
    p = _cosim(LONG, tmp_path)
    _wait_for_rows(tmp_path)
    p.send_signal(sig)
    out, err = p.communicate(timeout=60)            # never a hang
    assert p.returncode == 130, (out, err)
    assert "Traceback" not in err and "interrupted" in err
    assert not list(tmp_path.glob(f"*{TEMP_SUFFIX}")) and not (tmp_path / "long.nc").exists()
    with xr.open_dataset(tmp_path / "long.partial.nc") as ds:
        assert ds.sizes["time"] > 1000 and ds.attrs["status"] == "failed"
        assert float(ds["time"][-1]) > 0


@pytest.mark.slow
def test_repeated_interrupts_while_closing_still_leave_the_partial_file(tmp_path):
    p = _cosim(LONG, tmp_path)
    _wait_for_rows(tmp_path)
    for _ in range(30):
        p.send_signal(signal.SIGINT)
        time.sleep(0.005)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "Traceback" not in err
    assert not list(tmp_path.glob(f"*{TEMP_SUFFIX}"))
    with xr.open_dataset(tmp_path / "long.partial.nc") as ds:
        assert ds.sizes["time"] > 1000


def test_the_wall_clock_limit_stops_cleanly(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([*LONG, "--max-wall", "0.5"]) == 3          # the run did not finish: not bad input
    err = capsys.readouterr().err
    assert "wall-clock limit" in err and "partial results written" in err
    with xr.open_dataset(tmp_path / "long.partial.nc") as ds:
        assert ds.sizes["time"] > 10
    assert main([*LONG, "--max-wall", "nan"]) == 2
    assert "--max-wall" in capsys.readouterr().err


# -- the compiled-model cache ---------------------------------------------------------------------

SOURCE = """#include <math.h>
#include <string.h>
#include "cosim_model.h"
void cosim_residual(const cosim_ctx *c, double t, const double *y, const double *yp, double *r)
{ (void)c; (void)t; r[0] = yp[0] + y[0] * %s; }
void cosim_jacobian(const cosim_ctx *c, double t, const double *y, const double *yp, double cj, double *jv)
{ (void)c; (void)t; (void)y; (void)yp; jv[0] = cj + %s; }
void cosim_events(const cosim_ctx *c, double t, const double *y, const double *yp, double *g)
{ (void)c; (void)t; (void)y; (void)yp; (void)g; }
void cosim_outputs(const cosim_ctx *c, double t, const double *y, const double *yp, const int *w, double *o)
{ (void)c; (void)t; (void)y; (void)yp; (void)w; (void)o; }
void cosim_reset(const cosim_ctx *c, int k, double t, double *y, const double *yp)
{ (void)c; (void)k; (void)t; (void)y; (void)yp; }
"""


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(native_build, "_built", {})
    monkeypatch.setattr(native_build, "_loaded", {})
    return tmp_path / "cache"


def _fresh_process_build(source: str) -> str:
    """Build (or load from the cache) in a fresh process: a crash there cannot hide as a pass."""
    code = ("import sys; from cosim.solver.native import backend as nb; m = nb.build(sys.stdin.read()); "
            "print('cached' if m.cached else 'built')")
    proc = subprocess.run([sys.executable, "-c", code], input=source, capture_output=True, text=True,
                          env=os.environ, timeout=120)
    assert proc.returncode == 0, proc.stderr   # no SIGBUS, no traceback
    return proc.stdout.strip()


@pytest.mark.slow
def test_corrupted_cache_entries_are_rebuilt_never_loaded(cache):
    src = SOURCE % ("1.0", "1.0")
    assert _fresh_process_build(src) == "built"
    assert _fresh_process_build(src) == "cached"
    (so,) = cache.glob("*.so")
    data = so.read_bytes()
    so.write_bytes(data[: len(data) // 3])          # truncated (crashed every later run before)
    assert _fresh_process_build(src) == "built"
    other = SOURCE % ("2.0", "2.0")
    assert _fresh_process_build(other) == "built"
    (so_other,) = [p for p in cache.glob("*.so") if p != so]
    so.write_bytes(so_other.read_bytes())            # another model's library under this name
    assert _fresh_process_build(src) == "built"
    so.with_suffix(".sha256").unlink()               # no digest: not trusted
    assert _fresh_process_build(src) == "built"


@pytest.mark.slow
def test_stale_build_folders_are_removed(cache):
    cache.mkdir(parents=True)
    stale = cache / ".build-killed"
    stale.mkdir()
    old = time.time() - 7200
    os.utime(stale, (old, old))
    assert _fresh_process_build(SOURCE % ("3.0", "3.0")) == "built"
    assert not stale.exists()


# -- output targets --------------------------------------------------------------------------------

def test_non_regular_and_clashing_targets_are_refused_before_solving(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    os.mkfifo(tmp_path / "fifo.nc")
    (tmp_path / "folder.nc").mkdir()
    for args in (["-o", "fifo.nc"], ["-o", "folder.nc"], ["-o", "x.nc", "--png", "x.nc"], ["-o", "out.png"]):
        assert main(["run", *args]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error:") and "Traceback" not in err
    assert (tmp_path / "fifo.nc").is_fifo() and (tmp_path / "folder.nc").is_dir()
    assert main(["run", "oscillator", "--no-plot", "-o", "r.nc"]) == 0
    assert main(["plot", "r.nc", "-o", "r.nc"]) == 2 and "onto itself" in capsys.readouterr().err
    assert xr.open_dataset(tmp_path / "r.nc").sizes["time"] > 10   # the input survived


def test_default_names_are_sanitised(tmp_path, capsys, monkeypatch):
    sub = tmp_path / "work"
    sub.mkdir()
    monkeypatch.chdir(sub)
    for name, expected in (("../../evil", "evil.nc"), ("", "cosim.nc"), (".hidden", "hidden.nc"), ("a/b", "a_b.nc")):
        assert main(["run", "oscillator", "--no-plot", "--set", f"meta.name={name!r}".replace("'", '"'),
                     "--set", 'experiment.duration="1 s"']) == 0
        assert (sub / expected).is_file(), (name, sorted(p.name for p in sub.iterdir()))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"]   # nothing written outside


def test_stale_temporaries_of_dead_processes_are_removed(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    stale = tmp_path / f".r.nc.{dead}.abc123{TEMP_SUFFIX}"
    stale.write_bytes(b"x" * 100)
    assert main(["run", "oscillator", "--no-plot", "-o", "r.nc", "--set", 'experiment.duration="1 s"']) == 0
    assert not stale.exists()


# -- the scene boundary ----------------------------------------------------------------------------

def test_undecodable_deep_and_overflowing_scenes_are_scene_errors(tmp_path, capsys):
    from cosim.io.scene import bundled
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)) * 8)
    (tmp_path / "latin1.toml").write_bytes('[meta]\nname = "caf\xe9"\n'.encode("latin-1"))
    (tmp_path / "deep.toml").write_text("x = " + "[" * 5000 + "]" * 5000)
    (tmp_path / "utf16.toml").write_text(bundled("oscillator").read_text(), encoding="utf-16")
    for name, fragment in (("binary.toml", "not UTF-8"), ("latin1.toml", "not UTF-8"), ("deep.toml", "too deeply")):
        assert main(["run", str(tmp_path / name), "-o", str(tmp_path / "o.nc")]) == 2
        err = capsys.readouterr().err
        assert fragment in err and "Traceback" not in err
    assert main(["run", str(tmp_path / "utf16.toml"), "--no-plot", "-o", str(tmp_path / "u.nc")]) == 0  # BOM honoured
    for value, fragment in (('"2 kPa**99999"', "raised to the power 99999"), ("[" * 3000 + "]" * 3000, "too deeply")):
        assert main(["run", "oscillator", "--set", f"components.valve.params.snap_pressure={value}", "-o",
                     str(tmp_path / "o.nc")]) == 2
        err = capsys.readouterr().err
        assert fragment in err and "Traceback" not in err
    assert not (tmp_path / "o.nc").exists()


@pytest.mark.parametrize("setting, fragment", [
    ("solver.chatter_max=99999999999", "integer range"), ("solver.max_events=4611686018427387904", "integer range"),
    ("solver.atol=1e-300", "usable range"), ("solver.calc_init_dt=1e-300", "usable range"),
])
def test_solver_settings_beyond_what_the_driver_accepts_are_refused(tmp_path, capsys, setting, fragment):
    assert main(["run", "oscillator", "--set", setting, "-o", str(tmp_path / "o.nc")]) == 2
    assert fragment in capsys.readouterr().err
    assert main(["run", "oscillator", "--set", "solver.min_step=0.5", "--set", "solver.max_step=0.1", "-o",
                 str(tmp_path / "o.nc")]) == 2
    assert "must not exceed max_step" in capsys.readouterr().err


def test_a_write_failure_mid_run_is_a_clear_error_and_keeps_what_was_written(tmp_path, capsys, monkeypatch):
    # the disk filling up shows as an HDF5 error from netCDF4 on the next append
    from cosim.io import results
    real = results.StreamWriter.append
    calls = {"n": 0}

    def failing(self, t, columns):
        calls["n"] += 1
        if calls["n"] > 3:
            raise RuntimeError("NetCDF: HDF error")
        return real(self, t, columns)

    monkeypatch.setattr(results.StreamWriter, "append", failing)
    out = tmp_path / "o.nc"
    assert main(["run", "oscillator_benchmark", "--set", 'experiment.duration="2000 s"', "--set",
                 'experiment.output_interval="1 ms"', "--no-plot", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "cannot write the results" in err and "Traceback" not in err
    assert not out.exists() and not list(tmp_path.glob(f"*{TEMP_SUFFIX}"))
    with xr.open_dataset(tmp_path / "o.partial.nc") as ds:   # the three chunks written before
        assert ds.sizes["time"] > 3


@pytest.mark.parametrize("setting, fragment", [
    ('components.valve.params.snap_pressure="22 MPa"', "plausible range"),        # kPa meant
    ('components.actuator.params.rest_volume="10 m^3"', "plausible range"),       # mL meant
    ('components.actuator.params.initial_temperature="20 delta_degC"', None),     # not a parameter: unknown key
    ('environment.temperature="20 delta_degC"', "temperature difference"),
])
def test_implausible_values_and_temperature_differences_are_refused(tmp_path, capsys, setting, fragment):
    assert main(["run", "oscillator", "--set", setting, "-o", str(tmp_path / "o.nc")]) == 2
    err = capsys.readouterr().err
    assert (fragment or "unknown key") in err and "Traceback" not in err


def test_bind_applies_the_same_plausibility():
    from cosim.io import scene as scene_io
    from cosim.compiler.assembly import assemble
    from cosim.core.errors import SceneError
    sc = scene_io.load(scene_io.bundled("oscillator"))
    system = assemble(sc.components, sc.connections)
    with pytest.raises(SceneError, match="plausible range"):
        system.bind({"valve.snap_pressure": 22e6})


@pytest.mark.parametrize("setting", [
    ['components.actuator.params.extension_law="table"', "components.actuator.params.table_pressure=[0.0, 1e-320, 2e-320, 20e3]",
     "components.actuator.params.table_extension=[0.0, 0.1, 0.2, 0.3]"],
    ['components.actuator.params.extension_law="table"', "components.actuator.params.table_pressure=[0.0, 1e4, 1e4, 2e4]",
     "components.actuator.params.table_extension=[0.0, 0.1, 0.2, 0.3]"],
])
def test_tables_that_would_break_the_interpolant_are_refused(tmp_path, capsys, setting):
    args = [x for s in setting for x in ("--set", s)]
    assert main(["run", "oscillator", *args, "-o", str(tmp_path / "o.nc")]) == 2
    err = capsys.readouterr().err
    assert "components.actuator.params.table_pressure" in err and "Traceback" not in err


def test_an_unknown_backend_is_refused_by_the_python_api():
    from cosim.io import scene as scene_io
    from cosim.core.errors import SceneError
    from cosim.solver.simulate import run
    with pytest.raises(SceneError, match="solver.backend"):
        run(scene_io.load(scene_io.bundled("oscillator")), backend="fortran")


def test_the_progress_bar_shows_on_a_terminal_only(monkeypatch, capsys):
    import cosim.cli as cli
    with cli._progress(10.0) as p:
        assert p is None                      # pytest's stderr is not a terminal
    monkeypatch.setattr(cli.sys.stderr, "isatty", lambda: True, raising=False)
    with cli._progress(10.0) as p:
        p(4.0, 10.0)
        p(12.0, 10.0)                         # clipped at the end


def test_a_loose_rtol_is_warned_about():
    from cosim.io import scene as scene_io
    with pytest.warns(UserWarning, match="above 1e-3"):
        scene_io.load(scene_io.bundled("oscillator"), {"solver": {"rtol": 0.01}})


@pytest.mark.slow
def test_an_unusable_cache_folder_builds_privately(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("COSIM_CACHE_DIR", str(blocker / "cache"))   # cannot be created
    monkeypatch.setattr(native_build, "_built", {})
    monkeypatch.setattr(native_build, "_loaded", {})
    model = native_build.build(SOURCE % ("4.0", "4.0"))
    assert not str(model.path).startswith(str(blocker)) and model.path.exists()


def test_the_membrane_crossings_count_for_the_chatter_guard():
    from cosim.io import scene as scene_io
    from cosim.compiler.assembly import assemble
    from cosim.solver.problem import make_problem
    sc = scene_io.load(scene_io.bundled("oscillator"), {"components": {"valve": {"params": {"fidelity": "membrane"}}}})
    system = assemble(sc.components, sc.connections)
    pb = make_problem(system, sc.solver, 1.0, 0.1)
    groups = {ev.name: int(g) for ev, g in zip(system.events, pb.chatter_groups) if ev.component == "valve"}
    assert set(groups) == {"snap_open", "snap_close"}
    assert len(set(groups.values())) == 1 and min(groups.values()) >= 0   # one group: the valve's crossings
    assert pb.n_chatter > max(groups.values())
