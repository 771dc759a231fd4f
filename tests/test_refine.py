"""Nested mesh levels (``mesh.refine: k``): every node of level k is a node of level k+1."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from mpi4py import MPI
from scipy.spatial import cKDTree

from conftest import CONFIGS, coarse
from skin_fenicsx.config import ConfigError, config_from_dict, load_config
from skin_fenicsx.geometry import block_spec_from_config, create_geometry

COMM = MPI.COMM_WORLD


def _level(cfg, k):
    cfg = replace(cfg, mesh=replace(cfg.mesh, refine=k))
    geo = create_geometry(block_spec_from_config(cfg), COMM)
    x = np.vstack(COMM.allgather(geo.mesh.geometry.x))
    return geo, x


@pytest.mark.parametrize("width, patch", [(12.0, 1.0), (9.0, 1.0), (12.0, 0.6)])
def test_levels_are_nested_and_multiply_every_count(width, patch):
    """Square and oblong (y outer cells rounded); uniform and graded across the patch."""
    cfg = coarse(load_config(CONFIGS / "demo.yaml"), width=width)  # graded 1.3 in-plane
    cfg = replace(cfg, mesh=replace(cfg.mesh, patch_cells=3, patch_progression=patch))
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


def test_patch_grading_is_checked():
    with pytest.raises(ConfigError, match="mesh.patch_progression"):
        config_from_dict({"mesh": {"patch_progression": 1.5}})
    with pytest.raises(ConfigError, match="mesh.patch_progression.*hexahedron"):
        config_from_dict({"mesh": {"patch_progression": 0.5, "cell_type": "tetrahedron"}})


def test_refine_is_checked():
    with pytest.raises(ConfigError, match="mesh.refine"):
        config_from_dict({"mesh": {"refine": -1}})
    assert config_from_dict({"mesh": {"refine": 2}}).mesh.refine == 2
