"""The whole crawler (scene ``crawler``): pump, valve, force-balance actuator, kirigami body, planar gait.

Conservation and agreement, judged against the solver's tolerance:
* energy: over the run, the actuator's p_g dV (from the recorded pressure and volume) equals the
  wall's stored energy change + the body's work + the wall's viscous work + the feet's work, and
  the feet's work equals the friction dissipated (quasi-static feet: the rigid motion does no work);
* the table body and the lattice body give the same crawl (the table is the lattice's statics);
* without modules the body does not bend and the heading stays constant.
"""

from __future__ import annotations

import numpy as np
import pytest

import cosim
from cosim.io.scene import bundled, load


def crawl(fidelity="table", duration=4.0, interval="1 ms", **gait):
    return cosim.run(load(bundled("crawler"), {
        "experiment": {"duration": duration, "output_interval": interval},
        "components": {"body": {"params": {"fidelity": fidelity}}, "gait": {"params": gait}}}))


def integral(y, x):
    return float(np.trapezoid(y, x))


@pytest.fixture(scope="module")
def table_run():
    return crawl("table")


def test_energy_balance_of_the_crawler(table_run):
    r = table_run
    length = r["actuator.length"]
    work_in = integral(r["actuator.gauge_pressure"], r["actuator.volume"])     # p_g dV
    stored = r["actuator.wall_energy"][-1] - r["actuator.wall_energy"][0]
    body = integral(r["body.force"], length)
    damping = integral(r["actuator.damping_force"], length)
    feet = integral(r["gait.axial_force"], length)
    assert work_in > 1e-3   # a few cycles of a ~1 N, ~1 cm stroke
    # the trapezoid rule on 1 ms samples is good to ~1e-4 of the work
    assert work_in == pytest.approx(stored + body + damping + feet, rel=2e-3)
    # the feet's work is the friction dissipated (the robot does not bend: no bending-moment work)
    assert feet == pytest.approx(r["gait.dissipated"][-1], rel=2e-3, abs=1e-6)
    assert r["gait.dissipated"][-1] > 0.0


@pytest.mark.slow
def test_energy_balance_of_a_bending_crawler():
    # A rigid 1 x 4 constraint on the left: the body bends with its extension (6 deg), the wide feet
    # resist it with the ground's moment M, and M alpha' is work that must come from the pressure. The
    # body passes M d alpha/d eps to the actuator (strain_load): p_g dV = d(wall) + body + damping +
    # int axial_force dL + int strain_load d eps, and the feet dissipate axial_force L' + M (alpha +
    # beta)' (beta the compliant arc's deflection), so the strain term is int M d alpha. Without the
    # strain load (before) 6.5 % of the feet's work had no source. Trapezoid on 1 ms samples: ~1e-4.
    scene = load(bundled("crawler"), {"experiment": {"duration": "8 s", "output_interval": "1 ms"},
                                      "components": {"body": {"params": {"constraint_side": "left",
                                                                         "constraint_count": 4}}}})
    r = cosim.run(scene)
    assert np.degrees(np.abs(r["body.bending"]).max()) > 5.0
    length = r["actuator.length"]
    work_in = integral(r["actuator.gauge_pressure"], r["actuator.volume"])
    stored = r["actuator.wall_energy"][-1] - r["actuator.wall_energy"][0]
    body, damping = integral(r["body.force"], length), integral(r["actuator.damping_force"], length)
    feet = integral(r["gait.axial_force"], length)
    strain = integral(r["body.strain_load"], r["actuator.extension"])
    moment = r["gait.bending_moment"]
    assert strain > 0.03 * feet                                  # not negligible
    assert work_in == pytest.approx(stored + body + damping + feet + strain, rel=2e-4)
    assert strain == pytest.approx(integral(moment, r["body.bending"]), rel=2e-3)
    assert feet + strain == pytest.approx(r["gait.dissipated"][-1] - integral(moment, r["gait.bending_deflection"]),
                                          rel=2e-4)


def test_straight_crawl_keeps_its_heading_and_moves_forward(table_run):
    r = table_run
    assert np.abs(r["body.bending"]).max() < 1e-9
    assert np.abs(r["gait.mean_heading"]).max() < 1e-9
    assert np.abs(r["gait.centre_y"]).max() < 1e-9
    opens = [t for t, c, n in zip(r.event_time, r.event_component, r.event_name) if c == "valve" and n == "snap_open"]
    assert len(opens) >= 2
    assert r["gait.centre_x"][-1] > 2e-3    # moved forward by millimetres per cycle


@pytest.mark.slow
def test_table_and_lattice_bodies_crawl_alike(table_run):
    lattice = crawl("lattice")
    for name in ("actuator.extension", "gait.centre_x"):
        a, b = table_run[name], lattice[name]
        # the table interpolates the lattice's statics (PCHIP, 0.01 steps): agreement to ~1e-4 relative
        assert np.abs(a - b).max() < 1e-3 * np.abs(b).max() + 1e-6
