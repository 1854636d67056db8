"""The dense linear solver of small systems (cosim/solver/native/dense_solver.c): SUNDIALS' own LU, solved
over the factors' nonzeros only.

It must give SUNDlsMat_denseGETRS's solution bit for bit on the same factors (the same operations in
the same order, less the updates by exact zeros), so the native backend keeps taking the reference
backend's steps exactly (tests/solver/test_backends.py); it must solve the system to round-off, and report
a singular matrix.
"""

import numpy as np
import pytest

import cosim
from cosim.solver.native import backend as native_backend
from cosim.io.scene import bundled, load
from cosim.solver.simulate import build


@pytest.fixture(scope="module")
def crawler():
    system = build(load(bundled("crawler"), {"experiment": {"duration": "2 s"}}))
    return system, native_backend.build(system.c_source)


def _newton_matrix(system, seed, cj):
    """The model's own iteration matrix dF/dy + cj dF/dy' at a perturbed state."""
    model = system.python_model(linear_solver="dense")
    rng = np.random.default_rng(seed)
    z = system.z0 * (1 + 0.05 * rng.normal(size=system.n)) + 1e-3 * rng.normal(size=system.n)
    zp = 1e-2 * rng.normal(size=system.n)
    J = np.zeros((system.n, system.n))
    model["jacobian"](0.3, z, zp, np.zeros(system.n), cj, J, [0] * len(system.mode0))
    return J


@pytest.mark.parametrize("seed, cj", [(0, 10.0), (1, 1e3), (2, 1e6), (3, 1e9)])
def test_bit_for_bit_sundials_on_the_models_matrix(crawler, seed, cj):
    system, model = crawler
    A = _newton_matrix(system, seed, cj)
    assert 0.2 < np.count_nonzero(A) / A.size < 0.5       # a sparse matrix: zeros to skip
    b = np.random.default_rng(20 + seed).normal(size=system.n)
    x, x_ref = model.dense_solve(A, b)
    assert np.array_equal(x, x_ref)
    # backward stable: the residual at round-off of |A| |x|
    assert np.abs(A @ x - b).max() <= 1e-12 * (np.abs(A) @ np.abs(x)).max()


@pytest.mark.parametrize("n, density", [(1, 1.0), (2, 0.5), (7, 0.3), (16, 0.15), (40, 0.1), (40, 1.0)])
def test_bit_for_bit_sundials_on_random_sparse_matrices(crawler, n, density):
    _, model = crawler
    rng = np.random.default_rng(n)
    for _ in range(5):
        A = rng.normal(size=(n, n)) * (rng.random((n, n)) < density)
        A[np.arange(n), rng.permutation(n)] += 3.0       # nonsingular, pivoting needed
        b = rng.normal(size=n)
        x, x_ref = model.dense_solve(A, b)
        assert np.array_equal(x, x_ref)
        assert np.allclose(x, np.linalg.solve(A, b), rtol=1e-9, atol=1e-12)


def test_a_singular_matrix_is_reported(crawler):
    _, model = crawler
    A = np.eye(5)
    A[3, 3] = 0.0
    with pytest.raises(ValueError, match="808"):
        model.dense_solve(A, np.ones(5))


def test_a_run_takes_the_reference_backends_steps():
    """The crawler on both backends: the native dense solver against scikit-sundae's SUNLinSol_Dense,
    the same step and Newton counts (the solutions are the same bits)."""
    scene = load(bundled("crawler"), {"experiment": {"duration": "3 s", "output_interval": "0.1 s"}})
    runs = [cosim.run(scene, backend=b) for b in ("native", "reference")]
    stats = [r.attrs["stats"] for r in runs]
    assert stats[0]["linear_solver"] == "dense"
    for key in ("steps", "res_evals", "jac_evals", "nonlin_iters", "err_test_fails"):
        assert stats[0][key] == stats[1][key], key
    assert np.array_equal(runs[0]["gait.x"], runs[1]["gait.x"])
