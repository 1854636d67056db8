"""Inputs declared ``wired_with`` each other (a rate and its value) are wired together or not at all.

A kirigami_body whose ``extension`` is connected but whose ``extension_rate`` is not would read a zero
rate, so its ``bending_rate`` (and the gait's heading) would be silently wrong: the scene is refused
before solving, naming the missing input and what to connect to it. Components still build alone
(both unconnected: a body at rest).
"""

import re
from dataclasses import dataclass

import pytest

from cosim.components.body import KirigamiBody, KirigamiBodyParams
from cosim.compiler.assembly import Connection, assemble, check_wiring
from cosim.core.component import Component, Equations, Input, Var, param
from cosim.core.errors import SceneError
from cosim.io.scene import bundled, loads

CRAWLER = bundled("crawler").read_text()
RATE_LINK = r'\[\[connections\]\]\s*from = "actuator.extension_rate"\s*to = "body.extension_rate"\s*'
VALUE_LINK = r'\[\[connections\]\]\s*from = "actuator.extension"\s*to = "body.extension"\s*'


def _without(pattern: str) -> str:
    text, n = re.subn(pattern, "", CRAWLER)
    assert n == 1, "the bundled crawler scene no longer wires the body as this test expects"
    return text


def _problems(components, connections):
    return check_wiring(components, connections)[0]


def test_value_without_its_rate_is_refused_before_solving():
    with pytest.raises(SceneError) as info:
        loads(_without(RATE_LINK))
    assert len(info.value.problems) == 1
    key, message = info.value.problems[0]
    assert key == "connections"
    assert "body.extension_rate is not connected but body.extension is (from actuator.extension)" in message
    assert "connect actuator.extension_rate to it" in message
    assert 'from = "actuator.extension_rate", to = "body.extension_rate"' in message


def test_rate_without_its_value_is_refused():
    with pytest.raises(SceneError) as info:
        loads(_without(VALUE_LINK))
    (key, message), = info.value.problems
    assert "body.extension is not connected but body.extension_rate is" in message
    assert "connect actuator.extension to it" in message


@pytest.mark.parametrize("name", ["crawler", "phototaxis", "phototaxis_stroke"])
def test_bundled_body_scenes_load(name):
    scene = loads(bundled(name).read_text())
    assert any(c.type_name == "kirigami_body" for c in scene.components)


def test_a_body_alone_still_assembles():
    body = KirigamiBody("body", KirigamiBodyParams(fidelity="sector"))
    assert _problems([body], []) == []      # both inputs unconnected: a body at rest
    system = assemble([body], [])
    assert "body.bending_rate" in [v.name for v in system.outputs]


# -- the mechanism on summed inputs and on a faulty declaration -------------------------------------

@dataclass(frozen=True, kw_only=True)
class _NoParams:
    gain: float = param(1.0, unit="1", doc="unused")


class _Source(Component):
    type_name = "test_pair_source"
    Params = _NoParams
    outputs = (Var("shortening", "1", "a value", 0.1), Var("shortening_rate", "1/s", "its rate", 0.1),
               Var("pressure", "Pa", "unrelated", 1e3))

    def equations(self, s):
        return Equations(rows=[], outputs={"shortening": 0.1, "shortening_rate": 0.0, "pressure": 0.0})


class _Sink(Component):
    type_name = "test_pair_sink"
    Params = _NoParams
    inputs = (Input("shortening_left", "1", "summed value", summed=True, default=0.0),
              Input("shortening_rate_left", "1/s", "its rate", summed=True, default=0.0,
                    wired_with="shortening_left"))

    def equations(self, s):
        return Equations(rows=[], outputs={})


class _Faulty(_Sink):
    type_name = "test_pair_faulty"
    inputs = (Input("value", "1", "a value", default=0.0),
              Input("value_rate", "1/s", "its rate", default=0.0, wired_with="valu"))


def test_summed_pairs_need_as_many_connections_and_name_the_missing_source():
    comps = [_Source("a"), _Source("b"), _Sink("sink")]
    both = [Connection("a.shortening", "sink.shortening_left"), Connection("a.shortening_rate", "sink.shortening_rate_left"),
            Connection("b.shortening", "sink.shortening_left"), Connection("b.shortening_rate", "sink.shortening_rate_left")]
    assert _problems(comps, both) == []
    (key, message), = _problems(comps, both[:3])
    assert "input sink.shortening_rate_left has 1 connection but sink.shortening_left has 2" in message
    assert "connect b.shortening_rate to it" in message    # a is already wired to both
    assert _problems(comps, []) == []                       # neither: the defaults, consistent


def test_a_pair_naming_no_input_is_reported():
    (key, message), = _problems([_Faulty("f")], [])
    assert key == "components.f"
    assert "wired with 'valu', which is not one of its inputs" in message


STRAIN_LINK = r'\[\[connections\]\]\s*from = "body.strain_load"\s*to = "actuator.strain_load"\s*'


def test_the_grounds_bending_moment_without_its_strain_load_is_refused():
    """body.bending_moment wired but body.strain_load feeding nothing: the ground's bending work through
    the extension would reach no actuator (the energy balance would not close); refused before solving,
    naming the output and where it goes."""
    with pytest.raises(SceneError) as info:
        loads(_without(STRAIN_LINK))
    (key, message), = info.value.problems
    assert key == "connections"
    assert "input body.bending_moment is connected (from gait.bending_moment)" in message
    assert 'from = "body.strain_load", to = "actuator.strain_load"' in message
    # neither wired: a body on its own, no bending work to hand on
    text = re.sub(r'\[\[connections\]\]\s*from = "gait.bending_moment"\s*to = "body.bending_moment"\s*', "",
                  _without(STRAIN_LINK))
    loads(text)


class _Returner(_Sink):
    type_name = "test_return_faulty"
    inputs = (Input("moment", "1", "a moment", default=0.0, returned_by="work_out"),)


def test_a_return_naming_no_variable_is_reported():
    comps = [_Source("a"), _Returner("r")]
    (key, message), = _problems(comps, [Connection("a.shortening", "r.moment")])
    assert key == "components.r"
    assert "returned by 'work_out', which is not one of its variables" in message


def test_an_exported_selection_hands_its_strain_load_to_the_outside():
    """FMU export of the gait and the body alone (cosim.fmi.exporter.subsystem): body.strain_load goes to
    the actuator outside the selection, an FMU output, so the selection is not refused for it."""
    from cosim.fmi.exporter import subsystem
    sub = subsystem.select(loads(CRAWLER), ["gait", "body"])
    assert "body.strain_load" in sub.exposed
    assert "body.strain_load" in [v.name for v in sub.system.outputs]
