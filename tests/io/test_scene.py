"""Scene loading: quantities in SI, and every rejection rule reported before any solving.

Each bad-input case starts from a bundled scene with one change and asserts that the
SceneError names the exact key, the offending value and what is expected.
"""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from cosim.io import scene
from cosim.solver import simulate
from cosim.core import units
from cosim.compiler.assembly import assemble
from cosim.core.component import Component, Equations, param
from cosim.core.errors import SceneError

DEFAULT = scene.bundled("oscillator").read_text()
BENCHMARK = scene.bundled("oscillator_benchmark").read_text()

VALVE = "components.valve.params"
ACTUATOR = "components.actuator.params"
PUMP = "components.pump.params"


def _params(component: str, **values) -> dict:
    return {"components": {component: {"params": values}}}


def _problems(text: str, overrides: dict | None = None) -> list[tuple[str, str]]:
    with pytest.raises(SceneError) as info:
        scene.loads(text, overrides)
    return info.value.problems


def _messages(problems, key: str) -> list[str]:
    found = [msg for k, msg in problems if k == key]
    assert found, f"no problem for {key!r}; got {problems}"
    return found


def _assert_reported(problems, key: str, fragments) -> None:
    messages = _messages(problems, key)
    for fragment in fragments:
        assert any(fragment in m for m in messages), f"{fragment!r} not in the messages for {key}: {messages}"


# -- happy path --------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["oscillator", "oscillator_benchmark"])
def test_bundled_scenes_load_and_assemble(name):
    sc = scene.load(scene.bundled(name))
    assert sc.components and sc.connections
    assert sc.path.endswith(f"{name}.toml")
    assert sc.text == scene.bundled(name).read_text()
    system = assemble(sc.components, sc.connections)
    assert system.n > 0


def test_default_scene_values_are_si():
    sc = scene.load(scene.bundled("oscillator"))
    comps = {c.name: c for c in sc.components}
    assert sc.name == "pressure_oscillation"
    assert comps["actuator"].params.rest_volume == 1e-05          # "10 mL"
    assert comps["actuator"].params.rest_length == 0.14            # "14 cm"
    assert comps["pump"].params.flow_rate == 1.5e-06               # "1.5 mL/s"
    assert comps["valve"].params.snap_pressure == 22000.0          # "22 kPa"
    assert comps["valve"].params.reset_pressure == 12000.0
    assert comps["valve"].params.open_conductance == 2e-10
    assert sc.experiment.duration == 30.0                          # "30 s"
    assert sc.experiment.output_interval == 0.005                  # "5 ms"
    assert sc.solver.rtol == 1e-6 and sc.solver.backend == "native"


def test_benchmark_scene_values_are_si():
    sc = scene.load(scene.bundled("oscillator_benchmark"))
    comps = {c.name: c for c in sc.components}
    assert comps["supply"].params.gauge_pressure == 40000.0
    assert comps["valve"].params.snap_pressure == 25000.0
    assert comps["inlet"].params.conductance == 4.5e-11
    assert sc.experiment.output_interval == 0.05


@pytest.mark.parametrize("value, unit, expected", [
    ("10 mL", "m^3", 1e-05),
    ("25 kPa", "Pa", 25000.0),
    ("20 degC", "K", 293.15),
    ("2 mL/s", "m^3/s", 2e-06),
    ("1.5 mL/s", "m^3/s", 1.5e-06),
    ("5 ms", "s", 0.005),
    ("14 cm", "m", 0.14),
    ("0.2 bar", "Pa", 20000.0),
    ("40 %", "1", 0.4),
    ("2e-10 m^3/(s*Pa)", "m^3/(s*Pa)", 2e-10),
    (25000, "Pa", 25000.0),
    (1e-5, "m^3", 1e-05),
    (0.4, "1", 0.4),
    ("100 turn/s", "rad/s", 628.318530717959),
], ids=["mL", "kPa", "degC", "mL/s", "1.5mL/s", "ms", "cm", "bar", "percent", "conductance",
        "int-SI", "float-SI", "dimensionless", "turn/s"])
def test_quantities_convert_to_si_exactly(value, unit, expected):
    x = units.to_si(value, unit)
    assert isinstance(x, float)
    assert x == expected


def test_quantities_in_a_scene_convert_to_si():
    sc = scene.loads(DEFAULT, {"components": {
        "actuator": {"params": {"temperature": "20 degC", "rest_volume": "12 mL", "dead_volume": 1e-6}},
        "pump": {"params": {"flow_rate": "2 mL/s"}},
        "valve": {"params": {"snap_pressure": 25000, "reset_pressure": "0.12 bar"}},
    }})
    comps = {c.name: c for c in sc.components}
    assert comps["actuator"].params.temperature == 293.15
    assert comps["actuator"].params.rest_volume == 1.2e-05
    assert comps["actuator"].params.dead_volume == 1e-06           # plain numbers are SI
    assert comps["pump"].params.flow_rate == 2e-06
    assert comps["valve"].params.snap_pressure == 25000.0
    assert comps["valve"].params.reset_pressure == 12000.0


def test_ideal_pump_may_keep_an_infinite_stall_pressure():
    sc = scene.loads(DEFAULT, _params("pump", stall_pressure="inf Pa"))
    assert {c.name: c for c in sc.components}["pump"].params.stall_pressure == float("inf")


def test_short_duration_with_the_default_output_interval_is_accepted():
    sc = scene.loads('[experiment]\nduration = "1 ms"\n\n[components.air]\ntype = "atmosphere"\n')
    assert sc.experiment.duration == 0.001


# -- rejections by the scene loader ------------------------------------------------------

REJECTIONS = [
    # (id, base text, overrides, key, fragments of the message: the value and what is expected)
    ("unknown-top-level-key", DEFAULT, {"bogus": 1}, "bogus", ["unknown key", "components", "solver"]),
    ("unknown-meta-key", DEFAULT, {"meta": {"nmae": "x"}}, "meta.nmae", ["unknown key", "did you mean 'name'"]),
    ("unknown-solver-key", DEFAULT, {"solver": {"rtoll": 1e-6}}, "solver.rtoll",
     ["unknown key", "did you mean 'rtol'"]),
    ("unknown-experiment-key", DEFAULT, {"experiment": {"durations": "3 s"}}, "experiment.durations",
     ["unknown key", "did you mean 'duration'"]),
    ("unknown-param-key", DEFAULT, _params("valve", snap_pressur="25 kPa"), f"{VALVE}.snap_pressur",
     ["unknown key", "did you mean 'snap_pressure'"]),
    ("unknown-component-key", DEFAULT, {"components": {"valve": {"parms": {}}}}, "components.valve.parms",
     ["unknown key", "did you mean 'params'"]),
    ("unknown-component-type", DEFAULT, {"components": {"valve": {"type": "bistable_valv"}}},
     "components.valve.type", ["'bistable_valv'", "did you mean 'bistable_valve'", "pump"]),
    ("missing-component-type", DEFAULT, {"components": {"extra": {"params": {}}}}, "components.extra.type",
     ["required", "bistable_valve"]),
    ("wrong-dimension", DEFAULT, _params("valve", snap_pressure="25 m"), f"{VALVE}.snap_pressure",
     ["'25 m'", "[length]", "Pa"]),
    ("wrong-dimension-dimensionless", DEFAULT, _params("valve", critical_ratio="3 kg"), f"{VALVE}.critical_ratio",
     ["'3 kg'", "dimensionless"]),
    ("wrong-dimension-solver", DEFAULT, {"solver": {"max_step": "1 kPa"}}, "solver.max_step", ["'1 kPa'", "s"]),
    ("unreadable-unit", DEFAULT, _params("valve", snap_pressure="25 kPaa"), f"{VALVE}.snap_pressure",
     ["'25 kPaa'", "number followed by a unit"]),
    ("unreadable-no-number", DEFAULT, _params("valve", snap_pressure="kPa"), f"{VALVE}.snap_pressure",
     ["'kPa'", "number followed by a unit", "25 kPa"]),
    ("unreadable-empty", DEFAULT, _params("valve", snap_pressure=""), f"{VALVE}.snap_pressure",
     ["''", "number followed by a unit"]),
    ("quoted-number-without-unit", DEFAULT, _params("valve", snap_pressure="25000"), f"{VALVE}.snap_pressure",
     ["'25000'", "no unit", "Pa"]),
    ("not-a-number-type", DEFAULT, _params("valve", snap_pressure=[25]), f"{VALVE}.snap_pressure",
     ["[25]", "expected a number in Pa"]),
    ("boolean-for-number", DEFAULT, _params("valve", snap_pressure=True), f"{VALVE}.snap_pressure",
     ["true", "expected a number in Pa"]),
    ("nan", DEFAULT, _params("valve", snap_pressure=float("nan")), f"{VALVE}.snap_pressure",
     ["nan", "not a number"]),
    ("infinite", DEFAULT, _params("actuator", rest_volume="inf mL"), f"{ACTUATOR}.rest_volume",
     ["'inf mL'", "finite", "m^3"]),
    ("hertz-for-angular-frequency", DEFAULT, _params("valve", natural_frequency="100 Hz"),
     f"{VALVE}.natural_frequency", ["'100 Hz'", "ambiguous", "rad/s"]),
    ("bad-choice", DEFAULT, _params("valve", fidelity="membrain"), f"{VALVE}.fidelity",
     ["'membrain'", "'switch'", "'membrane'"]),
    ("bad-boolean", DEFAULT, _params("valve", initially_open="yes"), f"{VALVE}.initially_open",
     ["'yes'", "true or false"]),
    ("params-not-a-table", DEFAULT, {"components": {"valve": {"params": 3}}}, "components.valve.params",
     ["expected a table", "3"]),
    ("solver-not-a-table", DEFAULT, {"solver": 3}, "solver", ["expected a table", "3"]),
    ("experiment-not-a-table", DEFAULT, {"experiment": "long"}, "experiment", ["expected a table", "'long'"]),
    ("reset-equal-snap", DEFAULT, _params("valve", reset_pressure="22 kPa"), f"{VALVE}.reset_pressure",
     ["22000 Pa", "must be below snap_pressure = 22000 Pa"]),
    ("reset-above-snap", DEFAULT, _params("valve", reset_pressure="30 kPa"), f"{VALVE}.reset_pressure",
     ["30000 Pa", "must be below snap_pressure = 22000 Pa"]),
    ("negative-snap", DEFAULT, _params("valve", snap_pressure="-5 kPa"), f"{VALVE}.snap_pressure",
     ["'-5 kPa'", "must be positive", "Pa"]),
    ("negative-rest-volume", DEFAULT, _params("actuator", rest_volume="-10 mL"), f"{ACTUATOR}.rest_volume",
     ["'-10 mL'", "must be positive", "m^3"]),
    ("negative-rest-volume-si", DEFAULT, _params("actuator", rest_volume=-1e-5), f"{ACTUATOR}.rest_volume",
     ["-1e-05", "must be positive", "m^3"]),
    ("negative-dead-volume", DEFAULT, _params("actuator", dead_volume="-1 mL"), f"{ACTUATOR}.dead_volume",
     ["'-1 mL'", "must not be negative", "m^3"]),
    ("zero-rest-volume", DEFAULT, _params("actuator", rest_volume=0), f"{ACTUATOR}.rest_volume",
     ["0", "must be positive"]),
    ("negative-open-conductance", DEFAULT, _params("valve", open_conductance=-2e-10), f"{VALVE}.open_conductance",
     ["-2e-10", "must be positive", "m^3/(s*Pa)"]),
    ("negative-closed-conductance", DEFAULT, _params("valve", closed_conductance="-1e-12 m^3/(s*Pa)"),
     f"{VALVE}.closed_conductance", ["'-1e-12 m^3/(s*Pa)'", "must not be negative"]),
    ("negative-orifice-conductance", BENCHMARK, _params("inlet", conductance=-4.5e-11),
     "components.inlet.params.conductance", ["-4.5e-11", "must be positive"]),
    ("negative-flow-rate", DEFAULT, _params("pump", flow_rate="-2 mL/s"), f"{PUMP}.flow_rate",
     ["'-2 mL/s'", "must be positive", "m^3/s"]),
    ("supply-below-snap", BENCHMARK, _params("supply", gauge_pressure="20 kPa"), f"{VALVE}.snap_pressure",
     ["25000 Pa", "never be reached", "20000 Pa", "components.supply", "expected a snap pressure below"]),
    ("supply-at-snap", BENCHMARK, _params("supply", gauge_pressure="25 kPa"), f"{VALVE}.snap_pressure",
     ["25000 Pa", "never be reached", "components.supply"]),
    ("pump-stall-below-snap", DEFAULT, _params("pump", stall_pressure="20 kPa"), f"{VALVE}.snap_pressure",
     ["22000 Pa", "never be reached", "20000 Pa", "components.pump"]),
    ("duration-zero", DEFAULT, {"experiment": {"duration": 0}}, "experiment.duration", ["0", "must be positive", "s"]),
    ("duration-negative", DEFAULT, {"experiment": {"duration": "-1 s"}}, "experiment.duration",
     ["'-1 s'", "must be positive"]),
    ("duration-infinite", DEFAULT, {"experiment": {"duration": "inf s"}}, "experiment.duration",
     ["'inf s'", "finite"]),
    ("output-interval-zero", DEFAULT, {"experiment": {"output_interval": 0}}, "experiment.output_interval",
     ["0", "must be positive"]),
    ("output-interval-negative", DEFAULT, {"experiment": {"output_interval": "-5 ms"}},
     "experiment.output_interval", ["'-5 ms'", "must be positive"]),
    ("output-interval-above-duration", DEFAULT, {"experiment": {"output_interval": "40 s"}},
     "experiment.output_interval", ["40 s", "longer than the duration 30 s", "at most the duration"]),
    ("too-many-output-points", DEFAULT, {"experiment": {"duration": "1e6 s", "output_interval": "1 ms"}},
     "experiment.output_interval", ["0.001 s", "100 million"]),
    ("rtol-out-of-range", DEFAULT, {"solver": {"rtol": 0.5}}, "solver.rtol", ["0.5", "1e-14 ... 0.1"]),
    ("rtol-negative", DEFAULT, {"solver": {"rtol": -1e-6}}, "solver.rtol", ["-1e-06", "must be positive"]),
    ("rtol-with-unit", DEFAULT, {"solver": {"rtol": "1e-6 s"}}, "solver.rtol", ["'1e-6 s'", "dimensionless"]),
    ("bad-backend", DEFAULT, {"solver": {"backend": "fast"}}, "solver.backend", ["'fast'", "native", "reference"]),
    ("bad-integer-setting", DEFAULT, {"solver": {"max_num_steps": 1.5}}, "solver.max_num_steps",
     ["1.5", "positive integer"]),
    ("bdf-order", DEFAULT, {"solver": {"max_order": 7}}, "solver.max_order", ["7", "between 1 and 5"]),
    ("chatter-limits", DEFAULT, {"solver": {"chatter_warn": 100}}, "solver.chatter_warn",
     ["100", "chatter_max = 50"]),
]


@pytest.mark.parametrize("text, overrides, key, fragments", [r[1:] for r in REJECTIONS],
                         ids=[r[0] for r in REJECTIONS])
def test_rejected_before_solving(text, overrides, key, fragments):
    problems = _problems(text, overrides)
    _assert_reported(problems, key, fragments)
    # the rendered error carries the same "key: message" line
    err = SceneError(problems)
    assert any(line.strip().startswith(f"{key}: ") for line in str(err).splitlines())


def test_rejection_by_editing_the_toml_text():
    text = DEFAULT.replace('reset_pressure = "12 kPa"', 'reset_pressure = "25 kPa"')
    assert text != DEFAULT
    _assert_reported(_problems(text), f"{VALVE}.reset_pressure", ["25000 Pa", "snap_pressure = 22000 Pa"])


def test_invalid_toml_is_a_scene_error():
    problems = _problems(DEFAULT + "\n[broken\n")
    _assert_reported(problems, "scene", ["not valid TOML"])


def test_unknown_bundled_scene_and_unreadable_file(tmp_path):
    with pytest.raises(SceneError) as info:
        scene.bundled("no_such_scene")
    _assert_reported(info.value.problems, "scene", ["'no_such_scene'", "default"])
    with pytest.raises(SceneError) as info:
        scene.load(tmp_path / "missing.toml")
    _assert_reported(info.value.problems, "scene", ["missing.toml"])


def test_no_components():
    problems = _problems('[experiment]\nduration = "1 s"\n')
    _assert_reported(problems, "components", ["no components"])


def test_several_problems_are_reported_together():
    problems = _problems(DEFAULT, {
        "experiment": {"duration": 0},
        "solver": {"backend": "fast", "rtoll": 1},
        "components": {"actuator": {"params": {"rest_volume": "-10 mL"}},
                       "valve": {"params": {"reset_pressure": "30 kPa", "open_conductance": -1.0}},
                       "pump": {"params": {"flow_rate": "2 m"}}},
    })
    assert len(problems) >= 3
    keys = {k for k, _ in problems}
    assert {"experiment.duration", "solver.backend", "solver.rtoll", f"{ACTUATOR}.rest_volume",
            f"{VALVE}.open_conductance", f"{PUMP}.flow_rate"} <= keys


# -- a required parameter without default --------------------------------------------------

@dataclass(frozen=True, kw_only=True)
class _NeedsVolumeParams:
    volume: float = param(unit="m^3", positive=True, doc="a volume without default")


class _NeedsVolume(Component):
    type_name = "needs_volume"
    Params = _NeedsVolumeParams

    def equations(self, s):  # pragma: no cover - never assembled here
        return Equations(rows=[])


def test_missing_required_parameter(monkeypatch):
    monkeypatch.setitem(scene.COMPONENTS, "needs_volume", _NeedsVolume)
    problems = _problems(DEFAULT, {"components": {"tank": {"type": "needs_volume"}}})
    _assert_reported(problems, "components.tank.params.volume", ["required", "a volume without default", "m^3"])
    sc = scene.loads(DEFAULT, {"components": {"tank": {"type": "needs_volume", "params": {"volume": "1 L"}}}})
    assert {c.name: c for c in sc.components}["tank"].params.volume == 1e-3


# -- rejections by the assembly (connections) -----------------------------------------------

def _without(text: str, src: str, dst: str) -> str:
    block = f'[[connections]]\nfrom = "{src}"\nto = "{dst}"\n'
    assert block in text
    return text.replace(block, "")


def _replace_connection(text: str, src: str, dst: str, new_src: str, new_dst: str) -> str:
    old = f'from = "{src}"\nto = "{dst}"'
    assert old in text
    return text.replace(old, f'from = "{new_src}"\nto = "{new_dst}"')


CONNECTION_REJECTIONS = [
    ("missing-required-input", _without(DEFAULT, "atmosphere.pressure", "valve.p_out"), None,
     "connections", ["valve.p_out", "not connected", 'to = "valve.p_out"']),
    ("pump-curve-needs-outlet-pressure", DEFAULT, _params("pump", stall_pressure="30 kPa"),
     "connections", ["pump.outlet_pressure", "not connected"]),
    ("unknown-source", _replace_connection(DEFAULT, "pump.mass_flow", "actuator.mass_flow_in",
                                           "pump.mass_flo", "actuator.mass_flow_in"), None,
     "connections[0]", ["'pump.mass_flo'", "not a variable", "component.variable", "pump.mass_flow"]),
    ("unknown-target", _replace_connection(DEFAULT, "pump.mass_flow", "actuator.mass_flow_in",
                                           "pump.mass_flow", "actuator.mass_flow_inn"), None,
     "connections[0]", ["'actuator.mass_flow_inn'", "not an input", "component.input"]),
    ("unknown-component", _replace_connection(DEFAULT, "pump.mass_flow", "actuator.mass_flow_in",
                                              "pmp.mass_flow", "actuator.mass_flow_in"), None,
     "connections[0]", ["'pmp.mass_flow'", "not a variable"]),
    ("unit-mismatch", _replace_connection(DEFAULT, "atmosphere.pressure", "valve.p_out",
                                          "pump.mass_flow", "valve.p_out"), None,
     "connections[2]", ["pump.mass_flow [kg/s]", "valve.p_out [Pa]", "different dimensions"]),
    ("two-connections-to-one-input",
     DEFAULT + '\n[[connections]]\nfrom = "atmosphere.pressure"\nto = "valve.p_in"\n', None,
     "connections[5]", ["valve.p_in", "takes one connection", "actuator.pressure", "atmosphere.pressure"]),
]


@pytest.mark.parametrize("text, overrides, key, fragments", [r[1:] for r in CONNECTION_REJECTIONS],
                         ids=[r[0] for r in CONNECTION_REJECTIONS])
def test_connection_problems_rejected_at_load_and_by_the_assembly(text, overrides, key, fragments):
    # the loader checks the wiring with everything else (all problems at once) ...
    _assert_reported(_problems(text, overrides), key, fragments)
    # ... and the assembly checks it again for components and connections built in Python
    import tomllib
    from cosim.compiler.assembly import Connection
    comps = scene._components([], scene._merge(tomllib.loads(DEFAULT), overrides or {})["components"])
    cons = [Connection(c["from"], c["to"], f"connections[{i}]")
            for i, c in enumerate(tomllib.loads(text)["connections"])]
    with pytest.raises(SceneError) as info:
        assemble(comps, cons)
    _assert_reported(info.value.problems, key, fragments)


def test_table_and_wiring_problems_are_reported_together():
    text = _without(DEFAULT, "atmosphere.pressure", "valve.p_out").replace('duration = "30 s"', 'duration = "-1 s"')
    problems = _problems(text)
    keys = {k for k, _ in problems}
    assert {"experiment.duration", "connections"} <= keys


def test_wiring_to_a_component_that_failed_to_load_is_not_misreported():
    # the valve's params are bad: its connections are not judged (no false 'not a variable')
    problems = _problems(DEFAULT, _params("valve", reset_pressure="30 kPa"))
    assert [k for k, _ in problems] == ["components.valve.params.reset_pressure"]


def test_connection_without_from_or_to():
    text = DEFAULT + '\n[[connections]]\nfrom = "valve.mass_flow"\n'
    problems = _problems(text)
    _assert_reported(problems, "connections[5]", ["from", "to"])


# -- nothing is solved when the scene is bad -------------------------------------------------

@pytest.fixture
def no_solving(monkeypatch):
    def fail(*args, **kwargs):
        pytest.fail("the solver was called for an invalid scene")
    monkeypatch.setattr(simulate, "open_session", fail)


def test_run_rejects_a_bad_scene_file_before_solving(no_solving, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(DEFAULT.replace('duration = "30 s"', 'duration = "-3 s"'))
    with pytest.raises(SceneError) as info:
        simulate.run(path)
    _assert_reported(info.value.problems, "experiment.duration", ["'-3 s'", "must be positive"])


def test_run_rejects_bad_overrides_before_solving(no_solving):
    with pytest.raises(SceneError) as info:
        simulate.run(scene.loads(DEFAULT, {"experiment": {"output_interval": 0}}))
    _assert_reported(info.value.problems, "experiment.output_interval", ["must be positive"])


def test_run_rejects_bad_wiring_before_solving(no_solving, tmp_path):
    path = tmp_path / "unwired.toml"
    path.write_text(_without(DEFAULT, "actuator.pressure", "valve.p_in"))
    with pytest.raises(SceneError) as info:
        simulate.run(path)
    _assert_reported(info.value.problems, "connections", ["valve.p_in", "not connected"])
