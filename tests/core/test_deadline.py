"""One wall-clock limit over every stage before the solve (cosim/core/deadline.py): the table and
statics of the kirigami lattice, the assembly, code generation and compilation stop with
WallTimeExceeded naming the stage; the CLI and cosim.run map it to a stopped run (exit 3: the input was accepted, the run did not finish)."""

import contextlib
import io
import subprocess
import sys
import time

import pytest

from cosim import api
from cosim.cli import main
from cosim.components.kirigami import Lattice
from cosim.core import deadline
from cosim.core.errors import Interrupted, WallTimeExceeded
from cosim.robot import body_table, statics

LATTICE = '{fidelity = "table", n_width = 6, n_length = 30, table_points = 12}'   # a table not in any cache


def test_no_limit_never_stops_and_a_passed_limit_names_its_stage():
    deadline.check("anything")                        # no deadline in force
    assert deadline.timeout(600) == 600
    with deadline.wall_limit(0.0) as limit:
        time.sleep(0.001)
        assert limit.expired()
        with pytest.raises(WallTimeExceeded) as info:
            deadline.check("counting sheep")
        assert deadline.timeout(600) == 1e-3            # a subprocess started now times out at once
    exc = info.value
    assert isinstance(exc, Interrupted) and not exc.by_signal     # the CLI's exit 3, as --max-wall in a solve
    assert exc.stage == "counting sheep" and exc.limit == 0.0 and exc.elapsed > 0.0
    assert "wall-clock limit of 0 s reached while counting sheep" in str(exc)
    assert deadline.current() is None                 # the limit ends with its block


def test_a_nested_limit_never_extends_the_outer_one():
    with deadline.wall_limit(1.0) as outer:
        with deadline.wall_limit(100.0) as inner:
            assert inner is outer                     # the earlier end wins
        with deadline.wall_limit(0.01) as tighter:
            assert tighter is not outer and tighter.seconds == 0.01
        with deadline.wall_limit(None) as same:
            assert same is outer
        assert deadline.current() is outer


def test_the_lattice_statics_stop_inside_their_newton_iterations():
    lattice = Lattice(4, 14)
    solver = statics.LatticeStatics(lattice, (1.0, 0.25, 1 / 1200))
    with deadline.wall_limit(0.0), pytest.raises(WallTimeExceeded) as info:
        solver.stretch_path([0.0, 0.1])
    assert info.value.stage == statics.STAGE


def test_a_body_table_cut_short_names_the_table_and_stores_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(body_table, "table_folder", lambda: tmp_path)
    monkeypatch.setattr(body_table, "_MEMORY", {})
    key = {"n_width": 4, "n_length": 9, "theta0": 0.7, "k1": 0.25, "k2": 1 / 1200, "constraints": [],
           "max_extension": 0.3, "points": 7}
    with deadline.wall_limit(0.0), pytest.raises(WallTimeExceeded) as info:
        body_table.body_table(key)
    assert "computing the body's force-extension table (4 x 9 squares, 7 extensions)" in str(info.value)
    assert list(tmp_path.iterdir()) == []
    table = body_table.body_table(key)               # without a limit: computed and stored
    assert len(table.extension) == 7 and len(list(tmp_path.iterdir())) == 1


def test_cosim_run_max_wall_bounds_loading_and_assembly(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))
    with pytest.raises(WallTimeExceeded) as info:
        api.run("phototaxis_stroke", max_wall=1e-6)
    assert "nothing was solved" in str(info.value)


def test_the_cli_stops_a_slow_table_with_exit_3_naming_the_stage(tmp_path):
    # a fresh cache: the 6 x 30 table is computed; a limit of 10 ms passes before the solve
    env = {"COSIM_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", "phototaxis_stroke", "--no-plot", "-o",
                           str(tmp_path / "out.nc"), "--max-wall", "0.01",
                           "--set", f"components.body.params={LATTICE}"],
                          capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path)
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "stopped: wall-clock limit of 0.01 s reached while " in proc.stderr
    assert not (tmp_path / "out.nc").exists()


def test_a_run_within_its_limit_is_not_stopped():
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(["check", "oscillator"])
    assert code == 0, err.getvalue()
    result = api.run("oscillator", {"experiment.duration": "0.05 s"}, max_wall=600)
    assert result.attrs["status"] == "ok"
