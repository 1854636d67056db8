"""Recovery restarts ([solver] max_recoveries, cosim/solver/native/ida_driver.c and the reference backend).

A contact breaking away under a force drive is the case that defeats IDA's corrector: a tanh friction
law of width 1 um/s has an exponentially flat tail, the drive's damper is weak (0.1 N s/m), and IDA
stops with "corrector convergence failed" at the first breakaway (t = 0.516 s). A recovery restart
re-initialises consistently at IDA's last good step, as after an event, and the run goes on. It must
give the solution, not just any continuation: it agrees with the same run where more Newton
iterations let IDA pass the breakaway without a restart, the two backends recover at the same times,
the drive's power still balances its damper and the friction, and a restart is reported. Where the
re-initialisation at the failed step itself fails, the restart goes back to the state IDA last returned
(the last output row or event) and must again give the solution.
"""

import numpy as np
import pytest

import cosim
from cosim.core.errors import SceneError, SolverError
from cosim.io.scene import Connection, Experiment, Scene, SolverSettings, load, bundled
from cosim.components.gait import PlanarGait, PlanarGaitParams
from gait_models import ForceDrive, ForceDriveParams

HARSH = dict(friction="regularised", sigmoid="tanh", slip_velocity=1e-6,
             forward_friction=0.1, backward_friction=1.0, lateral_friction=1.0)
DAMPING = 0.1


def force_run(duration=1.4, **solver):
    drive = ForceDrive("drive", ForceDriveParams(damping=DAMPING))
    gait = PlanarGait("gait", PlanarGaitParams(**HARSH))
    scene = Scene("force", "", [drive, gait], [Connection("drive.length", "gait.length"),
                                               Connection("drive.length_rate", "gait.length_rate"),
                                               Connection("gait.axial_force", "drive.load")],
                  SolverSettings(rtol=1e-6, **solver), Experiment(duration=duration, output_interval=0.01))
    return cosim.run(scene)


@pytest.mark.slow
def test_without_restarts_the_breakaway_stops_the_run():
    with pytest.raises(SolverError, match="corrector convergence failed") as info:
        force_run(max_recoveries=0)
    assert info.value.time == pytest.approx(0.5156, abs=1e-3)


@pytest.fixture(scope="module")
def recovered():
    with pytest.warns(RuntimeWarning, match=r"recovery restart\(s\) after failed steps \(the first at t = 0.51"):
        return force_run()


def test_a_restart_passes_it_and_gives_the_solution(recovered):
    st = recovered.attrs["stats"]
    assert st["recoveries"] >= 1 and st["recovery_time"] == pytest.approx(0.5156, abs=1e-3)
    # the same problem passed by Newton's iteration alone (10 iterations instead of 4, no restart)
    direct = force_run(max_recoveries=0, max_nonlin_iters=10)
    assert direct.attrs["stats"]["recoveries"] == 0
    x, x0 = np.asarray(recovered["gait.x"]), np.asarray(direct["gait.x"])
    # both to rtol 1e-6: the crawl of ~0.8 m agrees to a few tolerances of the integrated path
    np.testing.assert_allclose(x, x0, rtol=0, atol=2e-5 * np.abs(x0).max())
    rate = np.asarray(recovered["drive.length_rate"])
    power = np.asarray(recovered["drive.force"]) * rate - DAMPING * rate ** 2
    np.testing.assert_allclose(power, recovered["gait.dissipation"], rtol=0, atol=2e-3 * np.abs(power).max())


def test_both_backends_recover_alike(recovered):
    with pytest.warns(RuntimeWarning, match="recovery restart"):
        ref = force_run(backend="reference")
    a, b = recovered.attrs["stats"], ref.attrs["stats"]
    assert (a["recoveries"], a["steps"]) == (b["recoveries"], b["steps"])
    assert a["recovery_time"] == pytest.approx(b["recovery_time"], rel=1e-12)
    np.testing.assert_allclose(recovered["gait.x"], ref["gait.x"], rtol=1e-9, atol=1e-12)


def test_a_restart_that_cannot_reinitialise_at_the_failed_step_goes_back_to_the_last_output():
    """Past t = 2.016 s the restart's own initialisation at IDA's last step fails (the flat tail again:
    that step's state is no consistent one): the restart then goes back to the state IDA last returned
    (the output row at 2.01 s; nothing was stored or applied after it) and the run finishes. It gives
    the solution: the drive's power balances over the whole run, both backends take the same steps and
    restarts, and the run with 10 Newton iterations (which restarts elsewhere) agrees to 2e-5 of the
    crawl."""
    with pytest.warns(RuntimeWarning, match=r"2 recovery restart\(s\)"):
        run = force_run(duration=2.5)
    st = run.attrs["stats"]
    assert st["recoveries"] == 2 and st["reinits"] == 3      # one re-initialisation failed, then went back
    rate = np.asarray(run["drive.length_rate"])
    power = np.asarray(run["drive.force"]) * rate - DAMPING * rate ** 2
    np.testing.assert_allclose(power, run["gait.dissipation"], rtol=0, atol=2e-3 * np.abs(power).max())
    with pytest.warns(RuntimeWarning, match="recovery restart"):
        ref = force_run(duration=2.5, backend="reference")
    assert (ref.attrs["stats"]["steps"], ref.attrs["stats"]["reinits"]) == (st["steps"], st["reinits"])
    np.testing.assert_allclose(run["gait.x"], ref["gait.x"], rtol=1e-9, atol=1e-12)
    with pytest.warns(RuntimeWarning, match="recovery restart"):
        other = force_run(duration=2.5, max_nonlin_iters=10)
    x, x0 = np.asarray(run["gait.x"]), np.asarray(other["gait.x"])
    assert np.abs(x - x0).max() <= 2e-5 * np.ptp(x0)


def test_a_failure_after_restarts_names_them():
    # one restart allowed: the second failure (t = 2.016 s) stops the run, and the error says how many
    # restarts came before it
    with pytest.raises(SolverError, match=r"after 1 recovery restart\(s\), the first at t = 0.51") as info:
        force_run(duration=2.5, max_recoveries=1)
    assert info.value.time == pytest.approx(2.0156, abs=1e-3)


@pytest.mark.parametrize("bad", [-1, 1.5, True, "ten"])
def test_max_recoveries_must_be_a_count(bad):
    with pytest.raises(SceneError, match="solver.max_recoveries"):
        load(bundled("oscillator"), {"solver": {"max_recoveries": bad}})
