"""Element kernels and linear solvers chosen by pattern (cosim.compiler.codegen.Kernel, cosim.solver.problem).

A conduction chain (tests/element_models.py) written once as node and link kernels must match
the same chain written as scalar rows, take the same steps on both backends, conserve energy
(sum C dT = Q t, a conservation law), and generate code that does not grow with the number of
elements. Band and sparse solvers must take the same steps as dense.
"""

import numpy as np
import pytest

from cosim.compiler.assembly import assemble
from cosim.io.scene import Experiment, Scene, SolverSettings
from cosim.solver.simulate import run
from element_models import ChainElements, ChainParams, ChainScalar


def _scene(cls, count=30, solver="dense", rtol=1e-8, duration=20.0):
    comp = cls("chain", ChainParams(count=count))
    return Scene("chain", "", [comp], [], SolverSettings(rtol=rtol, linear_solver=solver),
                 Experiment(duration=duration, output_interval=0.5))


@pytest.mark.parametrize("backend", ["native", "reference"])
def test_kernel_chain_matches_scalar_rows_step_for_step(backend):
    a = run(_scene(ChainElements), backend=backend)
    b = run(_scene(ChainScalar), backend=backend)
    assert a.attrs["stats"]["steps"] == b.attrs["stats"]["steps"]
    assert a.attrs["stats"]["res_evals"] == b.attrs["stats"]["res_evals"]
    # same operations in the same order: agreement to rounding
    np.testing.assert_allclose(a["chain.T"], b["chain.T"], rtol=1e-13)


def test_native_and_reference_agree_on_kernels():
    a = run(_scene(ChainElements), backend="native")
    b = run(_scene(ChainElements), backend="reference")
    assert a.attrs["stats"]["steps"] == b.attrs["stats"]["steps"]
    np.testing.assert_array_equal(a["chain.T"], b["chain.T"])   # bitwise: same residual bits


def test_energy_is_conserved_by_the_kernel_chain():
    # sum_k C (T_k(t) - T_k(0)) = Q t (heat only enters at node 0); C = 2 J/K, Q = 3 W
    r = run(_scene(ChainElements, count=50, rtol=1e-9))
    energy = 2.0 * (r["chain.T"] - 300.0).sum(axis=1)
    np.testing.assert_allclose(energy, 3.0 * r.time, rtol=1e-9, atol=1e-9)


def test_generated_code_does_not_grow_with_the_number_of_elements():
    small = assemble([ChainElements("chain", ChainParams(count=10))], [])
    large = assemble([ChainElements("chain", ChainParams(count=5000))], [])
    assert small.c_source == large.c_source            # one compiled model serves every size
    assert large.nnz == 5000 + 2 * 2 * 4999 - 2 * 4999   # diagonal + two off-diagonals
    scalar = assemble([ChainScalar("chain", ChainParams(count=200))], [])
    assert len(scalar.c_source) > 10 * len(small.c_source)


def test_kernel_jacobian_equals_the_derivative_of_the_residual():
    system = assemble([ChainElements("chain", ChainParams(count=12))], [])
    model = system.python_model()
    rng = np.random.default_rng(3)
    z, zp, cj = 1.0 + 0.1 * rng.standard_normal(system.n), rng.standard_normal(system.n), 7.0
    J = np.zeros((system.n, system.n))
    model["jacobian"](0.0, z, zp, None, cj, J, [])
    h = 1e-6
    for j in range(system.n):
        rp, rm, sp, sm = (np.zeros(system.n) for _ in range(4))
        e = np.zeros(system.n)
        e[j] = h
        model["residual"](0.0, z + e, zp + cj * e, rp, [])
        model["residual"](0.0, z - e, zp - cj * e, rm, [])
        np.testing.assert_allclose(J[:, j], (rp - rm) / (2 * h), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("backend", ["native", "reference"])
@pytest.mark.parametrize("solver", ["band", "sparse"])
def test_band_and_sparse_take_the_same_steps_as_dense(backend, solver):
    dense = run(_scene(ChainElements, count=60, solver="dense"), backend=backend)
    other = run(_scene(ChainElements, count=60, solver=solver), backend=backend)
    assert other.attrs["solver"]["linear_solver"] == solver
    assert other.attrs["stats"]["steps"] == dense.attrs["stats"]["steps"]
    np.testing.assert_allclose(other["chain.T"], dense["chain.T"], rtol=1e-11)


def test_auto_chooses_by_pattern():
    small = run(_scene(ChainElements, count=10, solver="auto"))
    large = run(_scene(ChainElements, count=400, solver="auto", duration=2.0))
    assert small.attrs["solver"]["linear_solver"] == "dense"
    assert large.attrs["solver"]["linear_solver"] == "band"


@pytest.mark.parametrize("bad", ["negative", "too-large", "float", "shape"])
def test_bad_connectivity_is_a_scene_error_naming_the_component(bad):
    from cosim.core.component import ElementSet
    from cosim.core.errors import SceneError
    from element_models import LINK

    class Broken(ChainElements):
        def elements(self):
            links = np.array([[0, 1], [1, 2]])
            if bad == "negative":
                links[1, 1] = -1
            elif bad == "too-large":
                links[1, 1] = 99
            elif bad == "float":
                links = links.astype(float)
            else:
                links = links[:, :1]
            return [ElementSet(LINK, links, np.array([[0, 1], [1, 2]]), np.ones((2, 1)))]

    with pytest.raises(SceneError) as info:
        assemble([Broken("chain", ChainParams(count=3))], [])
    assert "components.chain" in str(info.value) and "link" in str(info.value)
