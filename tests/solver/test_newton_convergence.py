"""Newton's convergence test of the native driver ([solver] newton_rate_floor, nonlin_conv_coef;
docs/verification.md, "Robustness").

IDA carries the rate constant ss = rate / (1 - rate) of its Newton iteration from one step to the next
and accepts a first correction of up to 0.33 / ss tolerances; where an algebraic unknown must jump (the
crawler's front feet breaking away at t ~ 0.11 s, the actuator's extension rate from 2e-3 to 5e-2 /s),
Newton crawls up the friction law's saturation and IDA accepts an unconverged point, from which no step
size converges. Flooring ss (conv_test in cosim/solver/native/ida_driver.c) removes that: the robot
then runs at rtol 1e-4 ... 1e-8 without a recovery restart, converging toward a tight reference.
"""

from __future__ import annotations

import math

import pytest

import cosim
from cosim.analysis.oscillation import cycle_metrics
from cosim.core.errors import SceneError, SolverError
from cosim.io.scene import bundled, load


def crawler(rtol, interval=0.01, duration=5.0, **solver):
    """The bundled crawler (table body, coupled feet law) at ``rtol``, stopping at the first failure."""
    over = {"solver": {"rtol": rtol, "max_recoveries": 0, **solver},
            "experiment": {"duration": duration, "output_interval": interval}}
    return load(bundled("crawler"), over)


def crawl_distance(res) -> float:
    """Distance [m] the arc's midpoint moved."""
    cx, cy = res["gait.centre_x"], res["gait.centre_y"]
    return math.hypot(float(cx[-1] - cx[0]), float(cy[-1] - cy[0]))


def oscillator(**solver):
    over = {"solver": {"rtol": 1e-6, **solver}, "experiment": {"duration": 10.0, "output_interval": 0.05}}
    res = cosim.run(load(bundled("oscillator_benchmark"), over))
    return res, cycle_metrics(res, "valve", "actuator.gauge_pressure").period


@pytest.mark.parametrize("key, value", [("newton_rate_floor", -1.0), ("newton_rate_floor", 1e4),
                                        ("newton_rate_floor", "fast"), ("nonlin_conv_coef", 2.0),
                                        ("nonlin_conv_coef", -0.1)])
def test_bad_newton_settings_are_refused_naming_the_key(key, value):
    with pytest.raises(SceneError, match=f"solver.{key}"):
        load(bundled("oscillator"), {"solver": {key: value}})


def test_the_floored_test_at_a_vanishing_floor_agrees_with_idas_own():
    # two paths to the same answer: IDA's built-in test and the driver's (floor 1e-9: never active)
    own, period_own = oscillator()
    floored, period_floored = oscillator(newton_rate_floor=1e-9)
    assert abs(period_floored - period_own) / period_own < 1e-5       # 10 x rtol
    # and a floor that binds makes Newton iterate more per step
    strict, period_strict = oscillator(newton_rate_floor=100.0)
    per_step = {k: r.attrs["stats"]["nonlin_iters"] / r.attrs["stats"]["steps"]
                for k, r in (("own", own), ("strict", strict))}
    assert per_step["strict"] > per_step["own"]
    assert abs(period_strict - period_own) / period_own < 1e-5


def test_a_smaller_convergence_coefficient_reaches_ida():
    own, period_own = oscillator()
    tight, period_tight = oscillator(nonlin_conv_coef=0.01)
    iters = [r.attrs["stats"]["nonlin_iters"] / r.attrs["stats"]["steps"] for r in (own, tight)]
    assert iters[1] > iters[0]
    assert abs(period_tight - period_own) / period_own < 1e-5


def test_idas_own_test_accepts_an_unconverged_breakaway():
    # the diagnosis: with IDA's test the crawler stops at its first breakaway at rtol 1e-4, in the
    # actuator (the extension rate), before 0.2 s; the floored test passes it (next test)
    with pytest.raises(SolverError) as info:
        cosim.run(crawler(1e-4, duration=1.0))
    assert info.value.component == "actuator" and info.value.time < 0.2


@pytest.fixture(scope="module")
def reference_distance():
    return crawl_distance(cosim.run(crawler(1e-8, newton_rate_floor=5.0)))


@pytest.mark.parametrize("interval", [1e-3, 0.1])
def test_the_crawler_runs_at_loose_tolerances_and_converges(reference_distance, interval):
    errors = {}
    for rtol in (1e-4, 1e-6):
        res = cosim.run(crawler(rtol, interval, newton_rate_floor=5.0))
        assert res.attrs["stats"]["recoveries"] == 0
        errors[rtol] = abs(crawl_distance(res) - reference_distance) / reference_distance
    # measured: 6e-5 at rtol 1e-4 and 1.4e-6 at 1e-6 (crawl 20.8 mm in 5 s): within a few rtol each,
    # and tightening rtol by 100 cuts the error by more than 10
    assert errors[1e-4] < 10 * 1e-4
    assert errors[1e-6] < 10 * 1e-6
    assert errors[1e-6] < 0.1 * errors[1e-4]

