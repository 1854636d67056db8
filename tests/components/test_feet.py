"""The two lumped feet of docs/performance.md §1 (components/feet.py): the 7-state oscillator against the
reference numbers, the friction law and its creep, steady sliding under a steady extension."""

from dataclasses import dataclass

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import cosim
from cosim.compiler.assembly import Connection
from cosim.core.component import Component, Equations, Var, param
from cosim.io.scene import Experiment, Scene, SolverSettings, bundled, load
from cosim.components.feet import LumpedFeet, LumpedFeetParams, STANDARD_GRAVITY
from cosim.components.friction import AXIS_LAWS

anisotropic_friction, creep_velocity = AXIS_LAWS["product"].force, AXIS_LAWS["product"].creep_velocity

# -- the 7-state oscillator of docs/performance.md §1 ---------------------------------------------------

def test_oscillator_with_feet_reproduces_the_performance_references():
    # docs/performance.md §1, discrete valve, rtol 1e-10 references: period 1.3872 s and crawl 9.30 mm per
    # cycle over 141 s = 101 openings = 100 cycles; crawl per cycle = (xf(141 s) - xf(0)) / 100 (its
    # `err x_f` is relative to the ~0.93 m crawled). The references are printed to 5 and 3 digits, so
    # the tolerance is half a unit of the last printed digit (5e-5 s, 5e-3 mm); at rtol 1e-10 our own
    # discretisation error is ~1e-9 relative (docs/performance.md §5: err ~ 3-4 rtol), far below that.
    sc = load(bundled("oscillator_benchmark"), {"solver": {"rtol": 1e-10},
                                                "experiment": {"duration": 141.0, "output_interval": 0.05}})
    r = cosim.run(sc, backend="native")
    names, comp = np.array(r.event_name), np.array(r.event_component)
    opens = np.asarray(r.event_time)[(comp == "valve") & (names == "snap_open")]
    assert len(opens) == 101
    period = (opens[-1] - opens[0]) / 100
    xf = r["feet.front_position"]
    crawl = (xf[-1] - xf[0]) / 100
    assert period == pytest.approx(1.3872, abs=5e-5)
    assert crawl * 1e3 == pytest.approx(9.30, abs=5e-3)
    # the rear foot follows: the gap between the feet stays within the actuator's stroke
    gap = r["feet.gap"]
    assert 0.05 * 0.9 < gap.min() and gap.max() < 0.05 * 1.34 * 1.01
    # friction only dissipates
    assert r["feet.dissipation"].min() > -1e-9


@pytest.mark.parametrize("backend", ["native", "reference"])
def test_backends_take_the_same_steps_with_feet(backend):
    sc = load(bundled("oscillator_benchmark"), {"solver": {"rtol": 1e-6}, "experiment": {"duration": 4.0}})
    r = cosim.run(sc, backend=backend)
    other = cosim.run(sc, backend="reference" if backend == "native" else "native")
    assert r.attrs["stats"]["steps"] == other.attrs["stats"]["steps"]
    x = r["feet.front_position"]
    np.testing.assert_allclose(x, other["feet.front_position"], rtol=0, atol=1e-3 * 1e-6 * 0.05)


# -- the friction law ------------------------------------------------------------------------------

def test_friction_law_limits_and_creep_inverse():
    n, mf, mb, vs = 0.98, 0.1, 0.8, 1e-4
    assert anisotropic_friction(1.0, n, mf, mb, vs) == pytest.approx(mf * n, rel=1e-12)     # v >> vs
    assert anisotropic_friction(-1.0, n, mf, mb, vs) == pytest.approx(-mb * n, rel=1e-12)
    assert anisotropic_friction(0.0, n, mf, mb, vs) == 0.0
    # mu_b > 3 mu_f: the forward branch peaks at N mubar^2 / (4 |dmu|) where tanh(v/vs) = mubar / (2 |dmu|)
    mean, half = (mf + mb) / 2, (mb - mf) / 2
    v = vs * np.arctanh(np.linspace(-0.999, 0.999, 4001))
    f = np.array([anisotropic_friction(x, n, mf, mb, vs) for x in v])
    peak = vs * math.atanh(mean / (2 * half))
    assert f.max() == pytest.approx(n * mean ** 2 / (4 * half), rel=1e-6)
    assert np.all(np.diff(f[v < peak]) > 0) and np.all(np.diff(f[v > peak]) < 0)
    # creep_velocity inverts the law below the Coulomb limits (round-off of atanh near the limit)
    for force in (-0.7 * mb * n, -0.1, 0.0, 0.03, 0.9 * mf * n):
        c = creep_velocity(force, n, mf, mb, vs)
        assert anisotropic_friction(c, n, mf, mb, vs) == pytest.approx(force, rel=1e-12, abs=1e-15)
    # isotropic: v = vs atanh(F / (mu N))
    assert creep_velocity(0.2, 1.0, 0.4, 0.4, vs) == pytest.approx(vs * math.atanh(0.5), rel=1e-14)
    with pytest.raises(ValueError, match="Coulomb limit"):
        creep_velocity(mf * n, n, mf, mb, vs)


@dataclass(frozen=True, kw_only=True)
class RampParams:
    rate: float = param(0.02, unit="1/s", doc="extension rate", source="test input")


class ExtensionRamp(Component):
    """eps = rate * t (a steady extension)."""
    type_name = "extension_ramp"
    Params = RampParams
    outputs = (Var("extension", "1", "axial extension", 0.1),)

    def equations(self, s):
        return Equations(rows=[], outputs={"extension": s.p.rate * s.t})


@pytest.mark.parametrize("backend", ["native", "reference"])
def test_steady_extension_slides_the_front_and_creeps_the_rear(backend):
    # Under eps = rate t the feet settle (accelerations vanish) to vf - vr = L0 rate and
    # Fmu(vf) + Fmu(vr) = 0: the front slides forward at ~L0 rate and the rear creeps backward at
    # the velocity where the regularised law transmits the front's friction force (creep_velocity).
    # A stiff link (1e4 N/m) makes the relaxation through the rear's creep slope fast (~0.4 s).
    # mu_b <= 3 mu_f keeps the law monotone: with the defaults (0.8 > 3 x 0.1) its static peak
    # makes the front stick and slip periodically under a steady drive instead of settling.
    rate = 0.02
    p = LumpedFeetParams(stiffness=1e4, forward_friction=0.3, backward_friction=0.8)
    feet = LumpedFeet("feet", p)
    scene = Scene("ramp", "", [ExtensionRamp("ramp", RampParams(rate=rate)), feet],
                  [Connection("ramp.extension", "feet.extension")], SolverSettings(rtol=1e-9),
                  Experiment(duration=6.0, output_interval=0.5))
    r = cosim.run(scene, backend=backend)
    n = p.foot_mass * STANDARD_GRAVITY
    law = lambda v: anisotropic_friction(v, n, p.forward_friction, p.backward_friction, p.slip_velocity)  # noqa: E731
    g = p.rest_length * rate
    vr = brentq(lambda vr: law(vr + g) + law(vr), -g, 0.0, xtol=1e-18, rtol=1e-14)
    vf = vr + g
    assert vr == pytest.approx(creep_velocity(-law(vf), n, p.forward_friction, p.backward_friction,
                                              p.slip_velocity), rel=1e-10)
    # settled to the solver's tolerance (velocity atol = 1e-9 * 0.01 m/s; 100 x for the slow tail)
    assert r["feet.front_velocity"][-1] == pytest.approx(vf, abs=1e-9)
    assert r["feet.rear_velocity"][-1] == pytest.approx(vr, abs=1e-9)
    assert r["feet.axial_force"][-1] == pytest.approx(law(vf), rel=1e-6)
    assert r["feet.dissipation"][-1] == pytest.approx(law(vf) * vf + law(vr) * vr, rel=1e-6)
