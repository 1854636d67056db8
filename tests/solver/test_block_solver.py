"""The bordered block-triangular linear solver (cosim/solver/block_plan.py, cosim/solver/native/block_solver.c).

Its plan must cover every Jacobian entry once and order the interior block lower triangular; its
solves must be exact linear algebra (against numpy's dense solve, to round-off relative to the
matrix's condition), its twin shortcut must hold only when the values really are twins, and a
simulation on it must agree with the band LU path and with the reference backend within the
solver's own tolerances.
"""

import numpy as np
import pytest
import scipy.sparse as sp

import cosim
from cosim.components.gait import point_feet
from cosim.solver import block_plan
from cosim.solver.native import backend as native_backend
from cosim.core.errors import SceneError
from cosim.solver.problem import choose_linear_solver
from cosim.io.scene import bundled, load
from cosim.solver.simulate import build


# the bundled crawler with the lattice body on two point feet (the gait's simplest form: this file
# tests the linear algebra, not the gait)
POINT_FEET = point_feet()


def lattice_scene(duration="2 s", **solver):
    return load(bundled("crawler"), {"experiment": {"duration": duration, "output_interval": "50 ms"},
                                     "components": {"body": {"params": {"fidelity": "lattice"}},
                                                    "gait": {"params": POINT_FEET}},
                                     "solver": solver})


@pytest.fixture(scope="module")
def lattice():
    system = build(lattice_scene())
    return system, block_plan.for_system(system), native_backend.build(system.c_source)


def dense(system, values):
    return sp.csc_matrix((values, system.rowidx, system.colptr), shape=(system.n, system.n)).toarray()


@pytest.mark.slow
def test_plan_covers_every_entry_once_and_is_block_lower_triangular(lattice):
    system, bp, _ = lattice
    assert bp is not None
    classified = np.concatenate([bp.diag_q, bp.low_q, bp.e_q, bp.f_q, bp.g_q])
    assert np.array_equal(np.sort(classified), np.arange(system.nnz))
    assert sorted(bp.row_perm) == list(range(system.n)) and sorted(bp.col_perm) == list(range(system.n))
    P = dense(system, np.ones(system.nnz))[bp.row_perm][:, bp.col_perm] != 0
    ni = bp.n_interior
    for k in range(bp.n_blocks):
        a, b = bp.block_start[k], bp.block_start[k + 1]
        assert not P[a:b, b:ni].any()                     # nothing above the diagonal blocks
        r, c = np.nonzero(P[a:b, a:b])
        assert (c - r).max(initial=0) <= bp.block_mu[k] and (r - c).max(initial=0) <= bp.block_ml[k]
    # the lattice: the equilibrium rows and their tangent rows, the same stiffness in other units
    sizes = np.diff(bp.block_start)
    assert sorted(sizes)[-2:] == [166, 166] and (bp.block_twin >= 0).sum() == 1
    assert all(system.variables[i].name.startswith(("body.",)) for i in bp.col_perm[:ni])
    assert bp.n_border == sum(not v.name.startswith("body.") for v in system.variables)   # the rest


def test_auto_takes_it_for_the_lattice_only(lattice):
    system, bp, _ = lattice
    assert choose_linear_solver(system)[0] == "block"
    assert block_plan.cost(bp) < 0.25 * block_plan.band_cost(system.n, *system.bandwidths())
    table = build(load(bundled("crawler"), {"components": {"gait": {"params": POINT_FEET}}}))
    assert block_plan.for_system(table) is None and choose_linear_solver(table)[0] == "dense"
    with pytest.raises(SceneError, match="solver.linear_solver.*'block'"):
        cosim.run(load(bundled("oscillator"), {"solver": {"linear_solver": "block"}}))


def _jacobian_values(system, seed, cj=50.0):
    """The model's own Jacobian at a perturbed state (so every block is a real lattice block)."""
    model = system.python_model(linear_solver="sparse")
    rng = np.random.default_rng(seed)
    z = system.z0 * (1 + 0.05 * rng.normal(size=system.n)) + 1e-3 * rng.normal(size=system.n)
    jv = np.zeros(system.nnz)
    model["jacobian"](0.0, z, np.zeros(system.n), np.zeros(system.n), cj, jv, [0] * len(system.mode0))
    return jv


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_solves_are_exact_on_the_models_jacobian(lattice, seed):
    system, bp, model = lattice
    jv = _jacobian_values(system, seed)
    A = dense(system, jv)
    b = np.random.default_rng(10 + seed).normal(size=system.n)
    x = model.block_solve(bp, jv, b)
    ref = np.linalg.solve(A, b)
    # backward-stable direct solve: residual at round-off of |A| |x|
    assert np.abs(A @ x - b).max() <= 1e-10 * (np.abs(A) @ np.abs(x)).max()
    assert np.allclose(x, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


def test_twins_used_only_when_the_values_are_twins(lattice):
    """Break the tangent block's equality with the equilibrium block: the solver must notice and
    factor it on its own (the answer stays exact); a general random matrix of the same pattern too."""
    system, bp, model = lattice
    jv = _jacobian_values(system, 3)
    k = int(np.where(bp.block_twin >= 0)[0][0])
    sel = np.isin(bp.diag_off, bp.twin_off[bp.twin_ptr[k]:bp.twin_ptr[k + 1]])
    broken = jv.copy()
    broken[bp.diag_q[sel][::7]] *= 1.5
    for values in (broken, np.random.default_rng(4).normal(size=system.nnz) + 30 * _diagonal(system)):
        A = dense(system, values)
        b = np.random.default_rng(5).normal(size=system.n)
        x = model.block_solve(bp, values, b)
        assert np.abs(A @ x - b).max() <= 1e-9 * (np.abs(A) @ np.abs(x)).max()


def _diagonal(system):
    cols = np.repeat(np.arange(system.n), np.diff(system.colptr))
    return (system.rowidx == cols).astype(float)


def test_a_singular_block_is_reported(lattice):
    system, bp, model = lattice
    jv = _jacobian_values(system, 6)
    k = int(np.argmax(np.diff(bp.block_start)))
    first_col = bp.col_perm[bp.block_start[k]]
    jv[system.colptr[first_col]:system.colptr[first_col + 1]] = 0.0    # a zero column in block k
    with pytest.raises(ValueError, match="808"):
        model.block_solve(bp, jv, np.ones(system.n))


@pytest.mark.slow
def test_crawl_on_the_block_solver_agrees_with_band_and_the_reference():
    runs = {ls: cosim.run(lattice_scene("4 s", linear_solver=ls)) for ls in ("block", "band")}
    ref = cosim.run(lattice_scene("4 s", linear_solver="block", backend="reference"))
    assert runs["block"].attrs["stats"]["linear_solver"] == "block"
    assert runs["block"].attrs["stats"]["backend"] == "native"
    assert ref.attrs["stats"]["backend"] == "reference"
    rtol = 1e-6   # the scene's rtol: the paths differ by round-off in the Newton solves only
    for name in ("gait.x", "actuator.extension", "actuator.pressure", "body.force"):
        a = np.asarray(runs["block"][name])
        for other in (runs["band"], ref):
            b = np.asarray(other[name])
            assert np.abs(a - b).max() <= 10 * rtol * np.abs(b).max(), name
    sb, sr = runs["block"].attrs["stats"], runs["band"].attrs["stats"]
    assert abs(sb["steps"] - sr["steps"]) <= 0.02 * sr["steps"]
