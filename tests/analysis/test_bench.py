"""``cosim bench`` (cosim/analysis/work_precision.py): work-precision of a scene.

The errors it reports must be the solver's: they fall with rtol (the Fig. 7 oscillator: from ~3e-3 at
rtol 1e-4 to ~1e-7 at 1e-8, each against rtol 1e-10),
event times shift less as rtol tightens, a tight run agrees with a tighter reference, and bad tolerances
are refused with the key before solving.
"""

import math
import subprocess
import sys

import pytest

from cosim.analysis import work_precision as bench
from cosim.core.errors import SceneError
from cosim.io.scene import bundled, load


def oscillator():
    return load(bundled("oscillator"), {"experiment": {"duration": "10 s"}})


def test_errors_fall_with_the_tolerance():
    rows = bench.work_precision(oscillator(), rtols=(1e-4, 1e-6, 1e-8))
    assert [r.failure for r in rows] == ["", "", ""]
    errors = [r.error for r in rows]
    assert errors[0] > errors[1] > errors[2] > 0
    # within a few hundred x rtol: the largest error sits at the valve's switching instants
    assert all(e < 500 * r.rtol for e, r in zip(errors, rows))
    shifts = [r.event_shift for r in rows]
    assert shifts[0] > shifts[1] > shifts[2] >= 0 and rows[0].events >= 6
    assert all(r.steps > 0 and r.wall > 0 for r in rows)
    text = bench.table(rows, bench.REFERENCE_RTOL)
    assert "1e-06" in text and "actuator." in text


def test_a_tight_run_next_to_a_tighter_reference_agrees_closely():
    (row,) = bench.work_precision(oscillator(), rtols=(1e-9,), reference_rtol=1e-9 / 2)
    assert row.error < 1e-6 and not math.isnan(row.event_shift)


@pytest.mark.parametrize("rtols, reference, key", [((0.5,), 1e-10, "rtol"), ((math.nan,), 1e-10, "rtol"),
                                                   ((), 1e-10, "rtol"), ((1e-6,), 1e-5, "reference_rtol")])
def test_bad_tolerances_are_refused_before_solving(rtols, reference, key):
    with pytest.raises(SceneError, match=key):
        bench.work_precision(oscillator(), rtols=rtols, reference_rtol=reference)


@pytest.mark.slow
def test_the_command_prints_the_table():
    out = subprocess.run([sys.executable, "-m", "cosim", "bench", "oscillator", "--rtol", "1e-5", "--rtol", "1e-7", "--repeats", "1",
                          "--set", 'experiment.duration="5 s"'], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "1e-05" in out.stdout and "1e-07" in out.stdout and "worst variable" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "cosim", "bench", "--repeats", "0"], capture_output=True, text=True,
                         timeout=300)
    assert bad.returncode == 2 and "repeats: 0: expected at least 1" in bad.stderr


def test_an_interrupt_stops_the_whole_bench(monkeypatch):
    """Ctrl-C during one tolerance's run ends the bench (not a failed row and on to the next one)."""
    from cosim.core.errors import Interrupted
    calls = []

    def interrupted(scene, repeats=1):
        calls.append(scene.solver.rtol)
        if len(calls) > 1:          # the reference runs, then the first swept rtol is interrupted
            raise Interrupted("interrupted at t = 1 s", time=1.0, partial=None, by_signal=True)
        return real(scene, repeats)

    real = bench.solve
    monkeypatch.setattr(bench, "solve", interrupted)
    with pytest.raises(Interrupted):
        bench.work_precision(oscillator(), rtols=(1e-4, 1e-6))
    assert calls == [bench.REFERENCE_RTOL, 1e-4]
