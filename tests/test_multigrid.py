"""The lattice multigrid of the displacement block (skin_fenicsx.solve.multigrid).

The prolongation must reproduce every trilinear function exactly (it is the embedding of
the coarse Q1 space), the coarse nodes must be the fine nodes on every other line, a mesh
that is not a lattice must be refused, and the `solver.blocks: mg` stack must give the
same answer as fresh-LU MUMPS.  Runs serially and under mpirun.
"""

from dataclasses import replace

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from skin_fenicsx.solve import multigrid

COMM = MPI.COMM_WORLD


def _graded(n, length, ratio):
    h = ratio ** np.arange(n)
    return np.concatenate([[0.0], np.cumsum(h) / h.sum() * length])


def _lattice(levels=2, base=(3, 2, 3)):
    """Owned dofs (3 components) of a graded box lattice nested ``levels`` times, split
    across the ranks by position."""
    lines = []
    for n, length, ratio in zip(base, (12.0, 9.0, 6.0), (1.3, 1.0, 0.7)):
        x = _graded(n, length, ratio)
        for _ in range(levels):  # halve every interval: nested lines
            x = np.sort(np.concatenate([x, 0.5 * (x[1:] + x[:-1])]))
        lines.append(x)
    X = np.array(np.meshgrid(*lines, indexing="ij")).reshape(3, -1).T
    X = np.repeat(X, 3, axis=0)
    comp = np.tile(np.arange(3), len(X) // 3)
    part = np.array_split(np.arange(len(X) // 3), COMM.size)[COMM.rank]
    rows = (3 * part[:, None] + np.arange(3)).ravel()
    return X[rows], comp[rows], lines


def _trilinear(X, comp):
    x, y, z = X.T
    return 1.0 + 0.3 * x - 0.2 * y + 0.7 * z + 0.05 * x * y * z + 0.1 * x * z + comp


def test_prolongation_reproduces_trilinear_functions():
    X, comp, lines = _lattice(levels=2)
    levels, Ps = multigrid.hierarchy(X, comp, COMM)
    assert len(levels) == 3
    for fine, P, coarse in zip(levels, Ps, levels[1:]):
        Xc = np.column_stack([coarse.lines[a][coarse.idx[:, a]] for a in range(3)])
        Xf = np.column_stack([fine.lines[a][fine.idx[:, a]] for a in range(3)])
        vc = P.createVecRight()
        vc.setArray(_trilinear(Xc, coarse.comp))
        vf = P.createVecLeft()
        P.mult(vc, vf)
        assert np.max(np.abs(vf.getArray() - _trilinear(Xf, fine.comp))) < 1e-12
    assert np.allclose(levels[-1].lines[0], _graded(3, 12.0, 1.3))


def test_coarse_nodes_are_every_other_line():
    X, comp, _ = _lattice(levels=1)
    levels, Ps = multigrid.hierarchy(X, comp, COMM)
    fine, coarse = levels[0], levels[1]
    n_even = COMM.allreduce(int(np.all(fine.idx % 2 == 0, axis=1).sum()))
    assert COMM.allreduce(len(coarse.comp)) == n_even
    for a in range(3):
        assert np.array_equal(coarse.lines[a], fine.lines[a][::2])
    # a coarse dof maps onto its own fine node with weight 1: P has one 1 in that row
    ai, aj, av = Ps[0].getValuesCSR()
    on = np.all(fine.idx % 2 == 0, axis=1)
    single = np.diff(ai) == 1
    assert np.all(single[on]) and np.allclose(av[ai[:-1][on]], 1.0)


def test_a_mesh_off_the_lattice_is_refused():
    X, comp, _ = _lattice(levels=1)
    X = X.copy()
    if COMM.rank == 0:
        X[:3, 0] += 1e-3  # one node moved off its line
    with pytest.raises(multigrid.LatticeError, match="not a tensor-product lattice"):
        multigrid.fine_level(X, comp, COMM)


def test_column_subdomains_cover_the_owned_dofs_once():
    X, comp, lines = _lattice(levels=1)
    level = multigrid.fine_level(X, comp, COMM)
    sets = multigrid.column_subdomains(level, COMM)
    start = COMM.exscan(len(comp)) or 0
    got = np.sort(np.concatenate([s.getIndices() for s in sets])) - start
    assert np.array_equal(got, np.arange(len(comp)))
    for s in sets:  # one (x, y) per column
        xy = level.idx[s.getIndices() - start][:, :2]
        assert len(np.unique(xy, axis=0)) == 1
    assert isinstance(sets[0], PETSc.IS)


@pytest.fixture(scope="module")
def lattice_scene():
    """Two steps of the paper scene on a small lattice with three nested levels."""
    from conftest import CONFIGS, shortened
    from skin_fenicsx.config import load_config

    cfg = shortened(load_config(CONFIGS / "demo.yaml"), 1.0)
    layers = tuple(replace(layer, cells=c) for layer, c in zip(cfg.layers, (1, 1, 2, 2)))
    cfg = replace(cfg, layers=layers,
                  mesh=replace(cfg.mesh, patch_cells=2, outer_cells=2, refine=1))
    return cfg


@pytest.mark.parametrize("cells", ["hexahedron", pytest.param("kuhn", marks=pytest.mark.slow)])
def test_mg_stack_matches_mumps(lattice_scene, cells):
    """On Q1 hexahedra the transfer is the exact embedding; on Kuhn tetrahedra (P1, not
    nested) it is trilinear interpolation, and the answer must be the same."""
    from test_solvers import ABS_T, REL_U, _solve, _with_solver

    cfg = lattice_scene
    if cells == "kuhn":
        cfg = replace(cfg, mesh=replace(cfg.mesh, cell_type="tetrahedron", tetrahedra="kuhn"))
    u_ref, T_ref, _ = _solve(_with_solver(cfg, linear="mumps", reuse=False, lag_jacobian=False,
                                          ew=False, mumps_blr=0.0))
    u, T, totals = _solve(_with_solver(cfg, linear="fieldsplit", blocks="mg", reuse=True))
    assert totals["linear"] > totals["newton"]  # a Krylov method really ran
    assert np.max(np.abs(u - u_ref)) <= REL_U * np.max(np.abs(u_ref))
    assert np.max(np.abs(T - T_ref)) <= ABS_T


def test_mg_stack_has_the_nested_levels(lattice_scene):
    from skin_fenicsx.app.scene import build_problem
    from skin_fenicsx.solve.newton import NewtonSolver

    cfg = replace(lattice_scene, solver=replace(lattice_scene.solver, linear="fieldsplit",
                                                blocks="mg"))
    problem = build_problem(cfg, COMM)
    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs,
                          problem.field_blocks(), cfg.solver)
    try:
        (mg,) = [k for k in newton._keep if isinstance(k, multigrid.LatticeMG)]
        # refine 1 of 4 x 4 x 6 intervals: 8 x 8 x 12 -> 4 x 4 x 6 -> 2 x 2 x 3
        assert mg.num_levels == 3
        assert [len(x) - 1 for x in mg.levels[-1].lines] == [2, 2, 3]
    finally:
        newton.destroy()
