"""What the ``cosim`` command tells about itself: its version, the scenes with their descriptions, the
component types and one type's declarations, a scene checked without solving, the exit codes."""

from __future__ import annotations

import pytest

from cosim import __version__
from cosim.cli import main
from cosim.io import scene as scene_io


def _run(capsys, *argv):
    code = main([*map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def test_version_and_the_exit_codes_in_the_help(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.strip() == f"cosim {__version__}"
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "exit codes:" in out and "130" in out and "solver stopped" in out
    for command in ("components", "info", "check", "scenes"):
        assert command in out


def test_scenes_are_listed_with_their_descriptions(capsys):
    code, out, _ = _run(capsys, "scenes")
    rows = {line.split()[0]: line.split(maxsplit=1)[1] for line in out.splitlines()}
    assert code == 0 and set(rows) == {p.stem for p in scene_io.BUNDLED.glob("*.toml")} | {"default"}
    assert rows["oscillator"].startswith("Pump -> actuator chamber") and "phototaxis" in rows["default"]


def test_components_and_info(capsys):
    code, out, _ = _run(capsys, "components")
    assert code == 0 and any(line.startswith("bistable_valve ") for line in out.splitlines())
    code, out, _ = _run(capsys, "info", "bistable_valve")
    assert code == 0
    assert "snap_pressure [Pa]: default 22000.0; > 0: gauge pressure P_c" in out and "(source: " in out
    assert "inputs:\n  p_in [Pa]" in out and "outputs:\n  mass_flow [kg/s]" in out
    code, _, err = _run(capsys, "info", "valve")
    assert code == 2 and err.startswith("error: 'valve' is not a component type (did you mean 'bistable_valve'?")


def test_check_assembles_without_solving(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, _ = _run(capsys, "check", "oscillator", "--set", 'experiment.duration="7 s"')
    assert code == 0, out
    assert "5 unknowns: 3 states, 2 algebraic" in out
    assert "valve.snap_open (rising)" in out and "valve.snap_close (falling)" in out
    assert "every 0.005 s over 7 s" in out and "    actuator.gauge_pressure [Pa] (output)" in out
    assert out.rstrip().endswith("(nothing was solved)") and not list(tmp_path.iterdir())
    code, out, _ = _run(capsys, "check")
    assert code == 0 and "scene phototaxis" in out and "world.lamp_1_on (at t = 90 s)" in out
    code, _, err = _run(capsys, "check", "oscillator", "--set", "solver.rtl=1")
    assert code == 2 and "solver.rtl: unknown key (did you mean 'rtol'?)" in err
    code, _, err = _run(capsys, "check", "nope")
    assert code == 2 and "no bundled scene 'nope'" in err
