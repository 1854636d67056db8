"""The kirigami body component (components/body.py) in the DAE, against the statics.

Driven by a prescribed extension eps(t): the in-DAE lattice (squares' equilibrium as algebraic
rows, hinge kernels) gives the statics' force and bending at the same stretch within the solver's
tolerance; the table agrees with the lattice; bending_rate is the time derivative of bending;
the sector fidelity is the annular-sector formula; the kernels' Jacobian is the residual's
derivative and the generated code does not grow with the lattice.
"""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from cosim.components.bending import sector_bending
from cosim.components.body import KirigamiBody, KirigamiBodyParams, curve_expression
from cosim.components.kirigami import physical_stiffness
from cosim.compiler.assembly import Connection, assemble
from cosim.core.component import Component, Equations, Row, Var, param
from cosim.core.errors import SceneError
from cosim.core.expr import cos, sin
from cosim.io.scene import Experiment, Scene, SolverSettings, loads
from cosim.solver.simulate import run
from cosim.robot.prepare import curve_of
from cosim.robot.statics import LatticeStatics


@dataclass(frozen=True, kw_only=True)
class SwingParams:
    amplitude: float = param(0.4, unit="1", doc="peak extension")
    period: float = param(2.0, unit="s", positive=True, doc="period of the swing")


class Swing(Component):
    """eps(t) = A (1 - cos(2 pi t/T))/2 and its exact rate (one dummy state: a clock)."""

    type_name = "test_extension_swing"
    Params = SwingParams
    states = (Var("clock", "s", "time", 1.0),)
    outputs = (Var("extension", "1", "prescribed extension", 0.3), Var("extension_rate", "1/s", "its rate", 0.3))

    def initial(self):
        return {"clock": 0.0}

    def equations(self, s):
        w = 2 * math.pi / s.p.period
        return Equations(rows=[Row(s.dx.clock - 1.0, 1.0)],
                         outputs={"extension": 0.5 * s.p.amplitude * (1 - cos(w * s.t)),
                                  "extension_rate": 0.5 * s.p.amplitude * w * sin(w * s.t)})


WIRES = [Connection("swing.extension", "body.extension"), Connection("swing.extension_rate", "body.extension_rate")]
SMALL = dict(n_width=4, n_length=6, constraint_side="right", constraint_first=2, constraint_count=3)


def _run(rtol=1e-7, duration=1.0, interval=0.02, **body):
    comps = [Swing("swing"), KirigamiBody("body", KirigamiBodyParams(**body))]
    scene = Scene("body", "", comps, WIRES, SolverSettings(rtol=rtol), Experiment(duration=duration, output_interval=interval))
    return run(scene), comps[1]


def _statics_of(body):
    p = body.params
    return LatticeStatics(body.lattice, physical_stiffness(p.c10, p.layer_thickness, p.hinge_thickness, p.hinge_length))


@pytest.fixture(scope="module")
def lattice_run():
    return _run(fidelity="lattice", **SMALL)


def test_lattice_body_in_the_dae_equals_the_statics_at_the_same_stretch(lattice_run):
    r, body = lattice_run
    eps = np.asarray(r["swing.extension"])
    force, alpha, _ = _statics_of(body).stretch_path(eps)
    rtol = 1e-7
    # algebraic rows solved by IDA's Newton iteration to its tolerance (atol = rtol x nominal)
    np.testing.assert_allclose(r["body.force"], force, rtol=20 * rtol, atol=20 * rtol * 1.0)
    np.testing.assert_allclose(r["body.bending"], alpha, rtol=20 * rtol, atol=20 * rtol * 0.1)
    assert float(np.max(r["body.force"])) > 0.1 and float(np.min(r["body.bending"])) < -0.02   # loaded, turns right


def test_lattice_bending_rate_is_the_time_derivative_of_bending(lattice_run):
    r, body = lattice_run
    t, alpha, rate = np.asarray(r.time), np.asarray(r["body.bending"]), np.asarray(r["body.bending_rate"])
    scale = float(np.max(np.abs(rate)))
    assert scale > 0.05
    # the chain rule on the statics: d alpha/d eps by central differences of the lattice's equilibria
    # (step 1e-5; the hinges' lock turns alpha(eps) within a few per cent of strain, too sharp for
    # differences of the 0.02 s output), times the prescribed rate
    eps, h = np.asarray(r["swing.extension"]), 1e-5
    statics = _statics_of(body)
    slope = (statics.stretch_path(eps + h)[1] - statics.stretch_path(eps - h)[1]) / (2 * h)
    np.testing.assert_allclose(rate, slope * np.asarray(r["swing.extension_rate"]), rtol=0, atol=1e-4 * scale)


def test_table_body_agrees_with_the_lattice(lattice_run):
    r_l, _ = lattice_run
    r_t, body = _run(fidelity="table", **SMALL)
    f_l, f_t = np.asarray(r_l["body.force"]), np.asarray(r_t["body.force"])
    a_l, a_t = np.asarray(r_l["body.bending"]), np.asarray(r_t["body.bending"])
    # PCHIP through statics every 1 % of strain: interpolation error only
    assert np.max(np.abs(f_t - f_l)) < 5e-3 * np.max(np.abs(f_l))
    assert np.max(np.abs(a_t - a_l)) < 5e-3 * np.max(np.abs(a_l))
    # its rate is the table's slope (central differences of the tabulated curve, step 1e-6: the hinges'
    # lock bends the curve too sharply for differences of the 0.02 s output) times the prescribed rate
    curve = curve_of(body.lattice_key())
    eps, h = np.asarray(r_t["swing.extension"]), 1e-6
    slope = np.array([(curve_expression(curve.extension, curve.bending, e + h)
                       - curve_expression(curve.extension, curve.bending, e - h)) / (2 * h) for e in eps])
    rate = np.asarray(r_t["body.bending_rate"])
    np.testing.assert_allclose(rate, slope * np.asarray(r_t["swing.extension_rate"]), rtol=0,
                               atol=1e-4 * np.max(np.abs(rate)))


def test_table_at_its_knots_is_the_statics():
    from cosim.robot.body_table import body_table
    body = KirigamiBody("body", KirigamiBodyParams(**SMALL))
    table = body_table(body.lattice_key())
    p = body.params
    k_l = physical_stiffness(p.c10, p.layer_thickness, p.hinge_thickness, p.hinge_length)[0]
    force, alpha, _ = _statics_of(body).stretch_path(table.extension[:10])
    np.testing.assert_allclose(k_l * p.square_side * table.force[:10], force, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(table.bending[:10], alpha, rtol=1e-9, atol=1e-12)


def test_sector_is_the_annular_sector_formula():
    r, _ = _run(fidelity="sector", n_width=4, n_length=14, constraint_side="left", constraint_count=4)
    lam = 1.0 + np.asarray(r["swing.extension"])
    np.testing.assert_allclose(r["body.bending"], sector_bending(lam, 1.0, 4, 4), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(r["body.bending"], (4 - 1) / (4 - 1) * (1 - 1 / lam), rtol=1e-14, atol=1e-15)
    rate = np.asarray(r["body.bending_rate"])
    np.testing.assert_allclose(rate, np.asarray(r["swing.extension_rate"]) / lam ** 2, rtol=1e-12, atol=1e-14)


@pytest.mark.slow
def test_table_cache_is_reused_from_disk_and_rebuilt_when_corrupt(tmp_path, monkeypatch):
    from cosim.robot import body_table as bt
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(bt, "_MEMORY", {})
    key = KirigamiBody("body", KirigamiBodyParams(n_width=4, n_length=4)).lattice_key()
    first = bt.body_table(key)
    files = list((tmp_path / "body_tables").glob("*.npz"))
    assert len(files) == 1 and not list((tmp_path / "body_tables").glob("*.cosim-tmp"))
    monkeypatch.setattr(bt, "_MEMORY", {})
    monkeypatch.setattr(bt, "compute", lambda params: pytest.fail("recomputed a cached table"))
    again = bt.body_table(key)
    np.testing.assert_array_equal(again.force, first.force)
    files[0].write_bytes(b"not a table")
    monkeypatch.undo()
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(bt, "_MEMORY", {})
    rebuilt = bt.body_table(key)
    np.testing.assert_array_equal(rebuilt.force, first.force)


def test_kernel_jacobian_equals_the_derivative_of_the_residual():
    body = KirigamiBody("body", KirigamiBodyParams(fidelity="lattice", n_width=2, n_length=3,
                                                  constraint_side="left", constraint_first=0, constraint_count=2))
    system = assemble([Swing("swing"), body], WIRES)
    model = system.python_model()
    rng = np.random.default_rng(5)
    z, zp, cj = 0.3 * rng.standard_normal(system.n), rng.standard_normal(system.n), 3.0
    J = np.zeros((system.n, system.n))
    model["jacobian"](0.3, z, zp, None, cj, J, [])
    h = 1e-6
    for j in range(system.n):
        rp, rm = np.zeros(system.n), np.zeros(system.n)
        e = np.zeros(system.n)
        e[j] = h
        model["residual"](0.3, z + e, zp + cj * e, rp, [])
        model["residual"](0.3, z - e, zp - cj * e, rm, [])
        np.testing.assert_allclose(J[:, j], (rp - rm) / (2 * h), rtol=1e-5, atol=1e-6)


def test_generated_code_does_not_grow_with_the_lattice():
    small = assemble([Swing("swing"), KirigamiBody("body", KirigamiBodyParams(fidelity="lattice", n_length=4))], WIRES)
    large = assemble([Swing("swing"), KirigamiBody("body", KirigamiBodyParams(fidelity="lattice", n_length=14))], WIRES)
    def kernels(src):
        return src[src.index("static void cosim_kernel0"):src.index("void cosim_residual")]
    assert kernels(small.c_source) == kernels(large.c_source)          # one kernel loop per hinge kind
    assert abs(len(small.c_source) - len(large.c_source)) < 0.01 * len(small.c_source)  # indices only
    assert large.n == 1 + 6 * 4 * 14 + 2 + 6


@pytest.mark.parametrize("params, key", [
    ('n_width = 3', "n_width"),
    ('n_length = 4.5', "n_length"),
    ('constraint_side = "top"', "constraint_side"),
    ('constraint_side = "left", constraint_first = 12, constraint_count = 4', "constraint_first"),
    ('fidelity = "fem"', "fidelity"),
    ('square_side = "-1 mm"', "square_side"),
])
def test_bad_body_parameters_are_scene_errors_naming_the_key(params, key):
    text = ('[components.body]\ntype = "kirigami_body"\nparams = { ' + params + ' }\n')
    with pytest.raises(SceneError) as info:
        loads(text)
    assert f"components.body.params.{key}" in str(info.value)


@pytest.mark.parametrize("fidelity", ["table", "lattice"])
def test_bind_scales_the_force_and_refuses_structural_values(fidelity):
    comps = [Swing("swing"), KirigamiBody("body", KirigamiBodyParams(fidelity=fidelity, **SMALL))]
    system = assemble(comps, WIRES)
    scene = Scene("body", "", comps, WIRES, SolverSettings(rtol=1e-8), Experiment(duration=0.5, output_interval=0.05))
    a = run(scene, system=system)
    b = run(scene, system=system.bind({"body.c10": 40e3}))       # E doubles: every force doubles
    np.testing.assert_allclose(b["body.force"], 2.0 * np.asarray(a["body.force"]), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(b["body.bending"], a["body.bending"], rtol=1e-6, atol=1e-9)
    for key in ("hinge_thickness", "n_length", "constraint_count"):
        with pytest.raises(SceneError) as info:
            system.bind({f"body.{key}": 3.0})
        assert f"components.body.params.{key}" in str(info.value) and "structural" in str(info.value)
