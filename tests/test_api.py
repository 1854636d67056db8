"""The Python API (cosim.api, offered by ``cosim``): the examples of docs/api.md and the README run as
written; ``set`` means what ``--set`` means; bad input is one SceneError naming the key; a streamed
result reads its file lazily; ``import cosim`` loads nothing heavy."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.core.errors import CosimError, SceneError
from cosim.io import scene as scene_io

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"experiment.duration": "3 s"}


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", path.read_text(encoding="utf-8"), flags=re.S | re.M)


def test_every_python_example_of_the_api_page_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    blocks = _python_blocks(ROOT / "docs" / "api.md")
    assert len(blocks) >= 5
    namespace: dict = {}
    for k, block in enumerate(blocks):   # in order, in one namespace: a page read top to bottom
        exec(compile(block, f"docs/api.md[python block {k}]", "exec"), namespace)
    assert (tmp_path / "oscillator.nc").is_file() and (tmp_path / "oscillator.png").is_file()
    assert (tmp_path / "long.nc").is_file()
    assert "solver.rtl -> unknown key (did you mean 'rtol'?)" in capsys.readouterr().out


@pytest.mark.parametrize("k", range(len(_python_blocks(ROOT / "README.md"))))
def test_every_python_example_of_the_readme_runs(k, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(_python_blocks(ROOT / "README.md")[k], f"README.md[python block {k}]", "exec"), {})


def test_set_takes_the_keys_and_values_of_the_command_line():
    given = {"solver.rtol": 1e-8, "components.valve.params.snap_pressure": "22 kPa",
             "components.valve.params.fidelity": '"membrane"', "experiment.duration": "3 s",
             "solver.max_order": "4", "experiment.record": ["valve.*"]}
    cli = [f"{k}={v}" for k, v in given.items() if isinstance(v, str)]
    nested = cosim.api.overrides(given)
    assert {k: v for k, v in nested.items()} == {
        "solver": {"rtol": 1e-8, "max_order": 4},
        "components": {"valve": {"params": {"snap_pressure": "22 kPa", "fidelity": "membrane"}}},
        "experiment": {"duration": "3 s", "record": ["valve.*"]}}
    from_cli = scene_io.overrides_from(cli)
    assert from_cli["components"] == nested["components"] and from_cli["solver"]["max_order"] == 4
    sc = cosim.load_scene("oscillator", set=given)
    assert sc.solver.rtol == 1e-8 and sc.components[2].params.snap_pressure == 22e3
    assert sc.experiment.record == ("valve.*",)


@pytest.mark.parametrize("bad, key", [
    ({"solver.rtl": 1e-8}, "solver.rtl"),
    ({"components.valve.params.snap_pressure": "22 m"}, "components.valve.params.snap_pressure"),
    ({"solver..rtol": 1}, "set"),
    ({"solver.rtol": 1e-8, "solver.rtol.x": 2}, "set['solver.rtol.x']"),
    ({"solver.rtol.x": 2, "solver.rtol": 1e-8}, "set['solver.rtol']"),
])
def test_bad_set_keys_and_values_are_one_scene_error_naming_the_key(bad, key):
    with pytest.raises(SceneError) as info:
        cosim.load_scene("oscillator", set=bad)
    assert [k for k, _ in info.value.problems] == [key], info.value.problems


def test_unknown_scenes_and_a_set_on_a_loaded_scene_are_refused():
    with pytest.raises(SceneError, match="no bundled scene 'nope'.*oscillator"):
        cosim.run("nope")
    sc = cosim.load_scene("oscillator")
    assert cosim.load_scene(sc) is sc
    with pytest.raises(SceneError, match="already loaded"):
        cosim.run(sc, set=SHORT)


@pytest.mark.parametrize("scene", [42, 3.5, ["oscillator"], {"name": "oscillator"}])
def test_a_scene_of_another_kind_is_a_scene_error_not_a_traceback(scene):
    with pytest.raises(SceneError, match="expected the name of a bundled scene, a scene file or a Scene"):
        cosim.run(scene)


def test_default_is_the_scene_make_run_runs():
    assert scene_io.bundled("default") == scene_io.bundled("phototaxis")
    listed = cosim.scenes()
    assert set(listed) == {p.stem for p in scene_io.BUNDLED.glob("*.toml")} | {"default"}
    assert all(listed.values()) and "phototaxis" in listed["default"]
    assert "run --stats" in (ROOT / "Makefile").read_text() and "run phototaxis" not in (ROOT / "Makefile").read_text()


def test_a_result_in_memory_and_one_streamed_to_a_file_hold_the_same_numbers(tmp_path):
    memory = cosim.run("oscillator", set={"experiment.duration": "6 s"})
    assert isinstance(memory, cosim.io.records.RunResult) and not memory.streamed
    with cosim.run("oscillator", set={"experiment.duration": "6 s"},
                   output=tmp_path / "s.nc") as streamed:
        assert streamed.streamed and streamed.path == tmp_path / "s.nc" and len(streamed.time) == 0
        np.testing.assert_array_equal(streamed["actuator.pressure"], memory["actuator.pressure"])
        assert streamed.events == memory.events and len(memory.events) >= 1
        assert memory.events[0].component == "valve" and memory.events[0].name == "snap_open"
        assert streamed.stats["steps"] == memory.stats["steps"] > 0
        assert streamed.save(tmp_path / "s.nc") == tmp_path / "s.nc"     # already there
        copy = streamed.save(tmp_path / "copy.nc")
        with pytest.raises(KeyError, match="no variable"):
            streamed["valve.nope"]
    from cosim.io.results import read_dataset
    saved = read_dataset(memory.save(tmp_path / "m.nc"))
    np.testing.assert_array_equal(saved["actuator.pressure"].values, read_dataset(copy)["actuator.pressure"].values)
    assert "'pressure_oscillation'" in repr(memory) and "streamed to" in repr(streamed)


def test_a_result_plots_beside_its_file(tmp_path):
    with cosim.run("oscillator", set=SHORT, output=tmp_path / "r.nc") as r:
        assert r.plot() == tmp_path / "r.png" and (tmp_path / "r.png").stat().st_size > 1000


def test_component_types_declare_their_parameters_inputs_and_outputs():
    types = cosim.component_types()
    assert set(types) == set(cosim.core.registry.COMPONENTS) | set(cosim.core.registry.ADAPTERS)
    valve = types["bistable_valve"]
    snap = valve.parameters["snap_pressure"]
    assert (snap.unit, snap.default, snap.bounds, snap.required) == ("Pa", 22e3, "> 0", False) and snap.source
    assert valve.parameters["fidelity"].choices == ("switch", "membrane")
    assert {"p_in", "p_out"} <= {i.name for i in valve.inputs} and "mass_flow" in {o.name for o in valve.outputs}
    assert all(t.summary for t in types.values())
    assert types["fmu"].note and types["fmu"].parameters["path"].unit == ""
    with pytest.raises(CosimError, match="'valve' is not a component type.*'bistable_valve'"):
        cosim.component_type("valve")


def test_import_cosim_loads_nothing_heavy_and_the_api_names_survive_the_subpackages():
    code = ("import sys, cosim; heavy = {'numpy', 'pint', 'xarray', 'matplotlib', 'dask', 'netCDF4'}; "
            "print(sorted(heavy & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}).stdout
    assert out.strip() == "[]", out
    import cosim.components.valve  # noqa: F401 - a subpackage import must not hide the API's names
    assert callable(cosim.scenes) and callable(cosim.component_types) and callable(cosim.run)
    with pytest.raises(AttributeError):
        cosim.no_such_name
