"""Nested mesh levels (``mesh.refine: k``): every node of level k is a node of level k+1."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from mpi4py import MPI
from scipy.spatial import cKDTree

from conftest import CONFIGS, coarse
from skin_fenicsx.config import ConfigError, config_from_dict, load_config
from skin_fenicsx.model.geometry import FACETS, block_spec_from_config, create_geometry

COMM = MPI.COMM_WORLD


def _level(cfg, k):
    cfg = replace(cfg, mesh=replace(cfg.mesh, refine=k))
    geo = create_geometry(block_spec_from_config(cfg), COMM)
    x = np.vstack(COMM.allgather(geo.mesh.geometry.x))
    return geo, x


@pytest.mark.parametrize("width, patch, cap", [(12.0, 1.0, None), (9.0, 1.0, None),
                                               (12.0, 0.6, None), (12.0, 1.0, 3.0),
                                               (9.0, 1.0, 3.0)])
def test_levels_are_nested_and_multiply_every_count(width, patch, cap):
    """Square and oblong (y outer cells rounded); uniform and graded across the patch;
    outer growth stopped at a largest cell."""
    cfg = coarse(load_config(CONFIGS / "demo.yaml"), width=width)  # graded 1.3 in-plane
    cfg = replace(cfg, mesh=replace(cfg.mesh, patch_cells=3, patch_progression=patch,
                                    outer_max_cell=cap))
    (g0, x0), (g1, x1) = _level(cfg, 0), _level(cfg, 1)
    dist, _ = cKDTree(x1).query(x0)
    # gmsh places nodes to about 1e-8 mm of round-off; cells are 0.01 mm thick at least
    assert dist.max() < 1e-7
    assert g1.num_cells() == 8 * g0.num_cells()
    c0, c1 = g0.cells_per_layer(), g1.cells_per_layer()
    assert all(c1[name] == 8 * c0[name] for name in c0)
    # n node levels along each axis become 2 n - 1: one new node inside every interval
    for axis in range(3):
        n0 = len(np.unique(np.round(x0[:, axis], 7)))
        assert len(np.unique(np.round(x1[:, axis], 7))) == 2 * n0 - 1


def test_a_non_nested_grading_would_be_caught():
    """The same cell counts with the grading of level 0 kept (re-graded, not
    subdivided) leave level-0 nodes off the finer mesh: the check above can fail."""
    cfg = coarse(load_config(CONFIGS / "demo.yaml"))
    _, x0 = _level(cfg, 0)
    regraded = replace(cfg, mesh=replace(cfg.mesh, patch_cells=4, outer_cells=8),
                       layers=tuple(replace(la, cells=2 * la.cells) for la in cfg.layers))
    _, x1 = _level(regraded, 0)
    dist, _ = cKDTree(x1).query(x0)
    assert dist.max() > 1e-3


def test_patch_grading_shrinks_cells_towards_the_punch_edge():
    cfg = coarse(load_config(CONFIGS / "demo.yaml"))
    cfg = replace(cfg, mesh=replace(cfg.mesh, patch_cells=4, patch_progression=0.5))
    _, x = _level(cfg, 0)
    a = cfg.indenter.half_width
    xs = np.unique(np.round(x[x[:, 0] <= a + 1e-9, 0], 7))
    h = np.diff(xs)
    assert len(h) == 4 and np.allclose(h[1:] / h[:-1], 0.5) and np.isclose(xs[-1], a)


@pytest.mark.parametrize("cap", [3.0, 2.75])
def test_outer_growth_stops_at_the_largest_cell(cap):
    """``mesh.outer_max_cell``: the outer cells grow at outer_progression up to at most
    that size, then stay uniform to the lateral face, outer_cells in all; at the uniform
    spacing every outer cell is that size."""
    cfg = coarse(load_config(CONFIGS / "demo.yaml"))  # 4 outer cells at 1.3 over 11 mm
    free = np.diff(np.unique(np.round(_level(cfg, 0)[1][:, 0], 7)))[cfg.mesh.patch_cells:]
    cfg = replace(cfg, mesh=replace(cfg.mesh, outer_max_cell=cap))
    _, x = _level(cfg, 0)
    a, L = cfg.indenter.half_width, cfg.mesh.length
    h = np.diff(np.unique(np.round(x[x[:, 0] >= a - 1e-9, 0], 7)))
    assert len(h) == 4 and np.isclose(h.sum(), L - a)
    assert free.max() > cap and h.max() <= cap + 1e-6  # the cap acts
    # one graded cell, then three uniform ones 1.3 times wider; or all uniform
    tail = h[1:] if cap > 2.75 else h
    assert np.allclose(tail, tail[0], rtol=1e-6)
    assert np.isclose(h[1] / h[0], 1.3 if cap > 2.75 else 1.0, rtol=1e-6)


def test_outer_max_cell_is_checked():
    """Too small for outer_cells to reach the lateral face, or on the extruded
    tetrahedra: an error that names the key and the value."""
    with pytest.raises(ConfigError, match="mesh.outer_max_cell.*0.4.*do not span"):
        config_from_dict({"mesh": {"outer_cells": 20, "outer_max_cell": 0.4}})
    with pytest.raises(ConfigError, match="mesh.outer_max_cell.*hexahedron"):
        config_from_dict({"mesh": {"outer_max_cell": 1.0, "cell_type": "tetrahedron"}})
    assert config_from_dict({"mesh": {"outer_cells": 20, "outer_max_cell": 0.6}}) \
        .mesh.outer_max_cell == 0.6


def test_patch_grading_is_checked():
    with pytest.raises(ConfigError, match="mesh.patch_progression"):
        config_from_dict({"mesh": {"patch_progression": 1.5}})
    with pytest.raises(ConfigError, match="mesh.patch_progression.*hexahedron"):
        config_from_dict({"mesh": {"patch_progression": 0.5, "cell_type": "tetrahedron"}})


def test_refine_is_checked():
    with pytest.raises(ConfigError, match="mesh.refine"):
        config_from_dict({"mesh": {"refine": -1}})
    assert config_from_dict({"mesh": {"refine": 2}}).mesh.refine == 2


@pytest.mark.slow
def test_kuhn_tetrahedra_split_the_box_grid_into_orthoschemes():
    """``mesh.tetrahedra: kuhn``: the same nodes as the hexahedra, six tetrahedra per box,
    every layer and tagged facet the same volume or area, and every tetrahedron an
    orthoscheme (its three path edges axis-parallel and mutually orthogonal), so that the
    P1 conduction matrix couples no node pair with a positive entry."""
    import dolfinx.fem.petsc as fem_petsc
    import ufl
    from dolfinx import fem

    from skin_fenicsx import compat

    cfg = coarse(load_config(CONFIGS / "demo.yaml"))
    hexes = create_geometry(block_spec_from_config(cfg), COMM)
    kcfg = replace(cfg, mesh=replace(cfg.mesh, cell_type="tetrahedron", tetrahedra="kuhn"))
    tets = create_geometry(block_spec_from_config(kcfg), COMM)
    assert compat.cell_name(tets.mesh) == "tetrahedron"
    assert tets.num_cells() == 6 * hexes.num_cells()
    # the nodes of all ranks, each once (ghosts appear on several ranks)
    xh, xt = (np.unique(np.round(np.vstack(COMM.allgather(g.mesh.geometry.x)), 10), axis=0)
              for g in (hexes, tets))
    assert len(xt) == len(xh) and cKDTree(xh).query(xt)[0].max() < 1e-9

    def measure(geo, form_of):
        return COMM.allreduce(fem.assemble_scalar(fem.form(form_of(geo))), op=MPI.SUM)

    for i, name in enumerate(hexes.layer_names, start=1):
        vols = [measure(g, lambda g: 1.0 * ufl.dx(domain=g.mesh, subdomain_data=g.cell_tags,
                                                  subdomain_id=i)) for g in (hexes, tets)]
        assert vols[1] == pytest.approx(vols[0], rel=1e-12), name
    for name in ("patch", "top_free", "bottom", "symmetry_x", "lateral_y"):
        areas = [measure(g, lambda g: 1.0 * g.ds(2)(FACETS[name])) for g in (hexes, tets)]
        assert areas[0] > 0 and areas[1] == pytest.approx(areas[0], rel=1e-12), name
    # the Laplacian's P1 matrix: no positive off-diagonal entry beyond round-off
    V = compat.function_space(tets.mesh, compat.lagrange_element("tetrahedron", 1))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    A = fem_petsc.assemble_matrix(fem.form(ufl.inner(ufl.grad(u), ufl.grad(v)) * ufl.dx))
    A.assemble()
    indptr, cols, vals = A.getValuesCSR()
    r0 = A.getOwnershipRange()[0]
    worst = 0.0
    for i in range(len(indptr) - 1):
        c, w = cols[indptr[i]:indptr[i + 1]], vals[indptr[i]:indptr[i + 1]]
        worst = max(worst, float(w[c != r0 + i].max() / w[c == r0 + i][0]))
    assert COMM.allreduce(worst, op=MPI.MAX) < 1e-12
