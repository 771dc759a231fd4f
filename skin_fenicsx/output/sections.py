"""Fields on the symmetry plane y = 0 at snapshot times, saved as small .npz files.

The paper shows ϑ, ‖σ‖ and ‖E‖ at the end of stage I over the quarter block (McBride
et al. 2016, Fig. 4a-c).  A run samples the same fields on the section y = 0 through the
indenter centre, so figures can be drawn later from files alone (see plots.py).

Sample grid: the x and z levels of the mesh vertices on the plane (a tensor grid for the
extruded block, hexahedra and tetrahedra alike), each interval split at its midpoint.
Even grid indices are vertex lines, odd ones cell midlines: P1 fields (u, ϑ) are exact
at every sample, and a DG0 cell field (‖σ‖, ‖E‖, J) is single-valued at the (odd, odd)
samples, one per section cell.

One file per snapshot, ``section_t<t>.npz`` (``t`` as ``%g`` in s), with 2D arrays of
shape (nz, nx): ``x``, ``z`` (reference, mm), ``x_def``, ``z_def`` (deformed, mm),
``temperature_C`` (if temperature is solved), ``cauchy_stress_norm`` (N/mm²),
``green_strain_norm``, ``J`` (if mechanics is solved); scalars ``t`` (s), ``y`` (mm),
``T_core_C``; 1D boolean ``vertex_x``, ``vertex_z`` marking the vertex lines.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from mpi4py import MPI

from ..config import KELVIN
from .points import PointEvaluator

__all__ = ["SectionSampler", "section_file"]


def section_file(outdir: Path, t: float) -> Path:
    """Path of the section file of snapshot time ``t`` (s) in a run directory.

    rundir.RunDirectory.section_files reads the same pattern back.
    """
    return Path(outdir) / f"section_t{t:g}.npz"


def _levels(values: np.ndarray, comm, scale: float) -> np.ndarray:
    """Sorted distinct values over all ranks (merged within 1e-9 scale)."""
    allv = np.concatenate(comm.allgather(np.asarray(values, dtype=np.float64)))
    allv = np.sort(allv)
    if allv.size == 0:
        return allv
    keep = np.concatenate([[True], np.diff(allv) > 1e-9 * scale])
    return allv[keep]


def _refine(levels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Levels with every interval's midpoint inserted; mask of the original levels."""
    out = np.empty(2 * len(levels) - 1)
    out[0::2] = levels
    out[1::2] = 0.5 * (levels[1:] + levels[:-1])
    mask = np.zeros(out.shape, dtype=bool)
    mask[0::2] = True
    return out, mask


class SectionSampler:
    """Samples a problem's fields on the plane y = ``y`` (reference configuration)."""

    def __init__(self, mesh, y: float = 0.0):
        comm = mesh.comm
        x = mesh.geometry.x
        scale = float(comm.allreduce(float(np.abs(x).max()) if x.size else 0.0, op=MPI.MAX))
        on = np.abs(x[:, 1] - y) <= 1e-9 * max(scale, 1.0)
        xs = _levels(x[on, 0], comm, scale)
        zs = _levels(x[on, 2], comm, scale)
        if len(xs) < 2 or len(zs) < 2:
            raise ValueError(f"no mesh vertices on the section plane y = {y} mm")
        self.y = float(y)
        self.xg, self.vertex_x = _refine(xs)
        self.zg, self.vertex_z = _refine(zs)
        X, Z = np.meshgrid(self.xg, self.zg)  # (nz, nx)
        self.X, self.Z = X, Z
        pts = np.column_stack([X.ravel(), np.full(X.size, self.y), Z.ravel()])
        self.evaluate = PointEvaluator(mesh, pts, "section points")
        self.comm = comm

    @property
    def shape(self) -> tuple[int, int]:
        return self.X.shape

    def sample(self, problem, cell_fields: dict | None = None, t: float = 0.0,
               T_core: float | None = None) -> dict:
        """Arrays of u, ϑ (°C) and the given DG0 cell fields on the section grid.

        ``cell_fields`` maps names (``cauchy_stress_norm``, ``green_strain_norm``, ``J``)
        to up-to-date DG0 functions, e.g. ``FieldWriter.cell_values()``.
        """
        shape = self.shape
        out = dict(t=np.float64(t), y=np.float64(self.y), x=self.X, z=self.Z,
                   vertex_x=self.vertex_x, vertex_z=self.vertex_z)
        if T_core is not None:
            out["T_core_C"] = np.float64(T_core - KELVIN)
        u = problem.displacement()
        if u is not None:
            uv = self.evaluate(u)
            out["x_def"] = self.X + uv[:, 0].reshape(shape)
            out["z_def"] = self.Z + uv[:, 2].reshape(shape)
            out["u"] = uv.reshape(shape + (3,))
        else:
            out["x_def"], out["z_def"] = self.X.copy(), self.Z.copy()
        T = problem.temperature()
        if T is not None:
            out["temperature_C"] = self.evaluate(T)[:, 0].reshape(shape) - KELVIN
        for name, fn in (cell_fields or {}).items():
            out[name] = self.evaluate(fn)[:, 0].reshape(shape)
        return out

    def write(self, outdir: Path, problem, cell_fields: dict | None = None, t: float = 0.0,
              T_core: float | None = None) -> Path:
        """Sample (collectively) and save ``section_t<t>.npz`` on rank 0, atomically."""
        data = self.sample(problem, cell_fields, t, T_core)
        path = section_file(outdir, t)
        if self.comm.rank == 0:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".npz", dir=path.parent)
            os.close(fd)
            try:
                np.savez_compressed(tmp, **data)
                os.chmod(tmp, 0o644)
                os.replace(tmp, path)
            except BaseException:
                if os.path.exists(tmp):
                    os.unlink(tmp)
                raise
        return path
