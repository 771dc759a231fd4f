"""Values of finite-element functions at fixed points, the same on every rank.

One evaluator serves the probe curves (line A-B) and the sections (plane y = 0).
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from .. import compat

__all__ = ["PointEvaluator"]


class PointEvaluator:
    """Values of a function (any value size) at fixed points, gathered on all ranks.

    Each point is evaluated by the lowest rank that owns a cell containing it, or, where
    no rank owns one, by the lowest rank with a ghost cell containing it (a point on a
    partition boundary may be found first in a ghost cell on every rank); the other
    ranks contribute zeros to a sum.  Evaluated functions must have up-to-date ghost
    values (``scatter_forward``), as the problem's and FieldWriter's copies do.

    Parameters
    ----------
    mesh
        The dolfinx mesh.
    points
        Array (n, 3) of reference coordinates (mm).
    what
        What the points are, for the error message when some lie outside the mesh.
    """

    def __init__(self, mesh, points: np.ndarray, what: str = "points"):
        self.mesh = mesh
        self.points = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        cells = compat.colliding_cells(mesh, self.points)
        comm = mesh.comm
        n_owned = mesh.topology.index_map(mesh.topology.dim).size_local
        # rank for an owned cell, size + rank for a ghost cell, 2 size for none
        key = np.where(cells < 0, 2 * comm.size,
                       np.where(cells < n_owned, comm.rank, comm.size + comm.rank))
        key = key.astype(np.int64)
        best = np.empty_like(key)
        comm.Allreduce(key, best, op=MPI.MIN)  # buffer reduction: elementwise minimum
        missing = np.where(best == 2 * comm.size)[0]
        if missing.size:
            raise ValueError(f"{missing.size} {what} lie outside the mesh, "
                             f"e.g. {self.points[missing[0]].tolist()}")
        self._local = np.where(best % comm.size == comm.rank)[0]
        self._cells = cells[self._local]

    def __call__(self, f) -> np.ndarray:
        """Array (points, value size) of ``f`` at the points."""
        shape = f.ufl_shape
        size = int(np.prod(shape)) if shape else 1
        vals = np.zeros((len(self.points), size))
        if self._local.size:
            vals[self._local] = np.asarray(
                f.eval(self.points[self._local], self._cells)).reshape(-1, size)
        out = np.empty_like(vals)
        self.mesh.comm.Allreduce(vals, out, op=MPI.SUM)
        return out
