"""The peer adapters of ``cosim bench --peers`` (cosim.analysis.peers): each integrates the oscillator's
equations and agrees with our native solution within its tolerance; the matched-error ratio on
synthetic work-precision curves."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from cosim.analysis.peers import casadi_idas, common, fmpy_cvode, scipy_ivp
from cosim.io.scene import bundled, load
from cosim.solver.simulate import build, run

T = 3.0       # s: two valve openings (the first at 1.465 s) and one closing


@pytest.fixture(scope="module")
def oscillator():
    sc = load(bundled("oscillator_benchmark"), {"experiment": {"duration": T}, "solver": {"rtol": 1e-10}})
    system = build(sc)
    res = run(sc, system=system)
    ref = common.from_result("native", 1e-10, res, 0.0)
    y0 = np.array([ref.values[v.name][0] for v in system.variables]) / system.nominal
    return sc, system, ref, y0, replace(common.CASES["oscillator"], duration=T)


def _agrees(peer, ref, case, rtol, events=True):
    """Pressure within 1e4 x rtol of the 40 kPa scale (the snaps' timing errors dominate it), the
    distance within 1e3 x rtol, and the event times within 1e3 x rtol x the period."""
    assert not peer.failure, peer.failure
    e = common.errors(peer, ref, case)
    assert e["pressure"] < 1e4 * rtol * 40e3
    assert e["distance"] < 1e3 * rtol
    if events:
        assert peer.event_names == ref.event_names == ["snap_open", "snap_close", "snap_open"]
        assert e["events"] < 1e3 * rtol * 1.4


@pytest.mark.parametrize("method", scipy_ivp.METHODS)
def test_scipy_agrees_with_native(oscillator, method):
    sc, system, ref, y0, case = oscillator
    peer = scipy_ivp.run(system, sc.solver, y0, T, 0.05, 1e-6, method)
    _agrees(peer, ref, case, 1e-6)
    assert peer.calls > 0 and len(peer.t) == len(ref.t)


def test_fmpy_agrees_with_native(oscillator, tmp_path):
    fmpy = pytest.importorskip("fmpy")
    from cosim.fmi.exporter import export_fmu
    sc, _, ref, _, case = oscillator
    unzipped = fmpy.extract(str(export_fmu(sc, tmp_path / "osc.fmu")), str(tmp_path / "u"))
    peer = fmpy_cvode.run(unzipped, ["feet.front_position", "actuator.pressure"], T, 0.05, 1e-6)
    _agrees(peer, ref, case, 1e-6, events=False)
    np.testing.assert_allclose(peer.t, ref.t)


def test_casadi_agrees_with_native(oscillator):
    pytest.importorskip("casadi")
    sc, system, ref, y0, case = oscillator
    peer = casadi_idas.run(system, sc.solver, y0, T, 0.05, 1e-6, jit=False)
    _agrees(peer, ref, case, 1e-6)
    assert peer.steps > 0


def test_dae_completion_solves_the_residual(oscillator):
    """The Newton elimination returns (y, y') on which the generated residual vanishes."""
    sc, system, ref, y0, _ = oscillator
    dae = common.Dae(system, sc.solver, T, 0.05)
    y = dae.start(y0)
    yy, yp = dae.complete(0.7, y[dae.dif] * 1.01)
    assert np.abs(dae.residual(0.7, yy, yp)).max() < 1e-9


def test_matched_ratio_on_synthetic_curves():
    # native: wall = 1e-3 * err^-0.25, exactly linear in log-log; a peer 10x slower at err 1e-4
    native = [(e, 1e-3 * e ** -0.25) for e in (1e-2, 1e-4, 1e-6)]
    ratio, inside = common.matched_ratio(1e-4, 10 * 1e-3 * 1e-4 ** -0.25, native)
    assert inside and ratio == pytest.approx(10.0, rel=1e-12)
    ratio, inside = common.matched_ratio(1e-5, 5e-3 * 1e-5 ** -0.25, native)      # between points
    assert inside and ratio == pytest.approx(5.0, rel=1e-12)
    ratio, inside = common.matched_ratio(1e-8, 2e-3 * 1e-8 ** -0.25, native)      # beyond: extrapolated
    assert not inside and ratio == pytest.approx(2.0, rel=1e-12)
    assert math.isnan(common.matched_ratio(float("nan"), 1.0, native)[0])
    assert math.isnan(common.matched_ratio(1e-3, 1.0, [])[0])
    # order of the points and failed (NaN) points do not matter
    shuffled = [native[2], (float("nan"), 1.0), native[0], native[1]]
    assert common.matched_ratio(1e-5, 1.0, shuffled) == common.matched_ratio(1e-5, 1.0, native)


def test_cli_rejects_bad_peers_options(capsys):
    from cosim.cli import main
    assert main(["bench", "--peers", "--budget", "0"]) == 2
    assert "--budget" in capsys.readouterr().err
    assert main(["bench", "--peers", "oscillator"]) == 2
    assert main(["bench", "--peers", "--rtol", "1e-12"]) == 2


def test_sweep_rows_and_ratios(monkeypatch):
    """The runner on a short oscillator with SciPy: every row has its errors; native against itself at
    its own errors is a ratio of exactly 1; the lines say what was skipped."""
    from cosim.analysis.peers import runner
    monkeypatch.setitem(common.CASES, "oscillator", replace(common.CASES["oscillator"], duration=T))
    said = []
    rows = runner.sweep(("oscillator",), rtols=(1e-4, 1e-6), peers=("scipy", "fonsim"), say=said.append)
    assert [r["peer"] for r in rows] == ["native", "scipy BDF", "scipy Radau", "scipy LSODA"] * 2
    assert not any(r["failure"] for r in rows)
    for r in rows:
        assert all(math.isfinite(r[m]) for m in ("distance", "period", "pressure"))
        if r["peer"] == "native":
            assert r["x_pressure"] == pytest.approx(1.0, rel=1e-12) and r["x_pressure_inside"]
    assert any(s.startswith("fonsim: skipped") for s in said)
    assert len(runner.table(rows)) == 2 + len(rows)
