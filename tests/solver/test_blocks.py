"""External blocks (cosim.solver.blocks, cosim_block in cosim/solver/native/cosim_model.h).

A leaky integrator written in C as a block (tests/blocks/leaky_integrator.c) -- rows, analytic
or finite-difference Jacobian, an event indicator and a state reset in its event update -- must
reproduce the closed form of its reset times, agree with the same equations written as a native
component, and run the same on both backends.
"""

import math
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from cosim.solver.blocks import ExternalBlock
from cosim.core.component import Component, Equations, Event, Input, Row, Var, param
from cosim.compiler.assembly import Connection
from cosim.core.errors import SceneError
from cosim.io.scene import Experiment, Scene, SolverSettings
from cosim.solver.simulate import run
from source_models import Constant, U

HERE = Path(__file__).resolve().parents[1]   # tests/
A, B, C, X_MAX, X_RESET = 2.0, 1.5, 3.0, 0.6, 0.1   # x_s = B U / A = 0.75 > X_MAX (U = 1)


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    out = tmp_path_factory.mktemp("block") / "libleaky.so"
    subprocess.run(["gcc", "-O2", "-fPIC", "-shared", "-std=c99", f"-I{HERE.parent / 'cosim' / 'solver' / 'native'}",
                    "-o", str(out), str(HERE / "blocks" / "leaky_integrator.c")], check=True)
    return str(out)


@dataclass(frozen=True, kw_only=True)
class LeakyParams:
    with_jacobian: bool = param(True, unit="", doc="the block provides its Jacobian")


class _LeakyDeclarations:
    """What both forms of the leaky integrator declare."""
    Params = LeakyParams
    states = (Var("x", "1", "integrator state", 1.0),)
    algebraics = (Var("z", "1", "output c x", 1.0),)
    inputs = (Input("u", "1", "input"),)

    def initial(self):
        return {"x": 0.0, "z": 0.0}


class LeakyBlock(_LeakyDeclarations, ExternalBlock):
    type_name = "leaky_block"
    factory = "leaky_integrator_create"

    def block_parameters(self):
        return [A, B, C, X_MAX, X_RESET, 1.0 if self.params.with_jacobian else 0.0]


class LeakyNative(_LeakyDeclarations, Component):
    """The block's equations written as a native component (the independent path)."""
    type_name = "leaky_native"
    events = (Event("over", 0),)

    def equations(self, s):
        return Equations(rows=[Row(s.dx.x + A * s.x.x - B * s.u.u, 1.0), Row(s.z.z - C * s.x.x, 1.0)],
                         events={"over": s.x.x - X_MAX}, resets={"over": {"x": X_RESET}})


def _scene(leaky, rtol=1e-9):
    return Scene("leaky", "", [Constant("src"), leaky], [Connection("src.u", "leaky.u")],
                 SolverSettings(rtol=rtol), Experiment(duration=3.0, output_interval=0.01))


def _block(library, with_jacobian=True):
    comp = LeakyBlock("leaky", LeakyParams(with_jacobian=with_jacobian))
    comp.library = library
    return comp


def closed_form_event_times(t_end):
    # x' = -A x + B U: x(t) = xs + (x0 - xs) exp(-A t); x0 = 0 first, X_RESET after each reset
    xs = B * U / A
    t = -math.log((X_MAX - xs) / (0.0 - xs)) / A
    period = -math.log((X_MAX - xs) / (X_RESET - xs)) / A
    out = []
    while t <= t_end:
        out.append(t)
        t += period
    return np.array(out)


@pytest.mark.parametrize("backend", ["native", "reference"])
def test_block_reset_times_match_the_closed_form(library, backend):
    r = run(_scene(_block(library)), backend=backend)
    expected = closed_form_event_times(3.0)
    assert len(r.event_time) == len(expected) >= 3
    np.testing.assert_allclose(r.event_time, expected, rtol=1e-6)
    np.testing.assert_allclose(r["leaky.z"], C * r["leaky.x"], rtol=1e-7, atol=1e-9)
    assert set(r.event_component) == {"leaky"}


@pytest.mark.parametrize("with_jacobian", [True, False])
def test_block_agrees_with_the_same_equations_written_natively(library, with_jacobian):
    block = run(_scene(_block(library, with_jacobian)))
    native = run(_scene(LeakyNative("leaky")))
    np.testing.assert_allclose(block.event_time, native.event_time, rtol=1e-7)
    np.testing.assert_allclose(block["leaky.x"], native["leaky.x"], rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("with_jacobian", [True, False])
def test_block_runs_identically_on_both_backends(library, with_jacobian):
    a = run(_scene(_block(library, with_jacobian)), backend="native")
    b = run(_scene(_block(library, with_jacobian)), backend="reference")
    assert a.attrs["stats"]["steps"] == b.attrs["stats"]["steps"]
    np.testing.assert_allclose(a["leaky.x"], b["leaky.x"], rtol=1e-12, atol=1e-14)


def test_a_missing_block_library_is_a_scene_error(tmp_path):
    comp = _block(str(tmp_path / "nothing.so"))
    with pytest.raises(SceneError) as info:
        run(_scene(comp))
    assert "components.leaky" in str(info.value) and "nothing.so" in str(info.value)


def test_a_cascade_of_logged_events_is_stopped_by_the_chatter_guard(library):
    # a reset to just below the threshold fires again after ~1e-9 s: a Zeno cascade of logged events
    # without a mode change (as a membrane's crossings would be); the guard names the component
    import cosim.core.errors

    class Zeno(LeakyBlock):
        def block_parameters(self):
            return [A, B, C, X_MAX, X_MAX - 1e-9, 1.0]

    for comp in (Zeno("leaky"), LeakyNative("leaky")):
        if isinstance(comp, LeakyNative):
            comp.equations = lambda s: Equations(
                rows=[Row(s.dx.x + A * s.x.x - B * s.u.u, 1.0), Row(s.z.z - C * s.x.x, 1.0)],
                events={"over": s.x.x - X_MAX}, resets={"over": {"x": X_MAX - 1e-9}})
        else:
            comp.library = library
        for backend in ("native", "reference"):
            with pytest.raises(cosim.core.errors.SolverError) as info, pytest.warns(RuntimeWarning, match="chatter"):
                run(_scene(comp), backend=backend)
            assert info.value.component == "leaky" and "chatter" in str(info.value)
            assert info.value.time == pytest.approx(closed_form_event_times(3.0)[0], rel=1e-3)
