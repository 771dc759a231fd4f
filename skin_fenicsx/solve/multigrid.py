"""Geometric multigrid for the displacement block on nested tensor-product meshes.

The hexahedral (and Kuhn-tetrahedral) meshes of :mod:`skin_fenicsx.model.geometry` put their
nodes on a lattice: the product of one set of coordinate lines per axis.  ``mesh.refine:
k`` halves every interval, so the lines of level k − 1 are every other line of level k.
That is all this module needs: the prolongation from a coarse level to the next finer
one is the tensor product of 1D linear interpolation on the coordinate lines, read off
the dof coordinates alone, without a coarse mesh.  For Q1 hexahedra it is the exact
embedding of the coarse space; for Kuhn tetrahedra it is a trilinear transfer between
non-nested P1 spaces.  The coarse operators are Galerkin products Pᵀ A P (PCMG), so a
coarse level sees exactly the physics of the fine one, layers and all.

The smoother is the part the layers decide.  A cell of the 0.02 mm stratum corneum is
25-150 times wider than thick, so the stiffness couples nodes through the thickness
hundreds of times more strongly than in-plane, and E changes by 2·10⁵ from layer to layer
down a column.  Point smoothers (Jacobi, SOR) do not reduce errors that are smooth along
the strong direction; the classical remedy for anisotropy in one direction is a line
smoother along it.  Here each vertical column of nodes is one block of a block-Jacobi
smoother (PCASM, no overlap, a sparse LU per column), accelerated by Chebyshev.  With
full coarsening and this smoother the iteration counts grow little with the level (24
to 31 GMRES iterations per Newton step from 42,000 to 2.4 million dofs on 2 ranks,
docs/scaling.md).  The coarsest level is factorised by MUMPS.
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

__all__ = ["LatticeError", "Level", "hierarchy", "column_subdomains", "LatticeMG",
           "configure_options"]

#: Coordinates closer than this (mm) are one coordinate line.
_TOL = 1e-9


class LatticeError(ValueError):
    """The dofs do not sit on a tensor-product lattice of coordinate lines."""


class Level:
    """The owned dofs of one level: lattice indices (n, 3), component (n,), lines."""

    def __init__(self, idx: np.ndarray, comp: np.ndarray, lines: list):
        self.idx, self.comp, self.lines = idx, comp, lines

    @property
    def dims(self) -> list:
        return [len(x) for x in self.lines]

    def coarsenable(self, min_intervals: int = 2) -> bool:
        """Every axis has an even number of intervals, at least 2 * ``min_intervals``."""
        return all((n - 1) % 2 == 0 and (n - 1) // 2 >= min_intervals for n in self.dims)


def _lines(x: np.ndarray, comm) -> np.ndarray:
    keys = np.unique(np.round(x / _TOL).astype(np.int64))
    return np.unique(np.concatenate(comm.allgather(keys))) * _TOL


def fine_level(X: np.ndarray, comp: np.ndarray, comm) -> Level:
    """The lattice of the owned dofs with coordinates ``X`` (n, 3) and components ``comp``.

    Raises :class:`LatticeError` when the global dofs are not exactly (lines in x) ×
    (lines in y) × (lines in z) × components, i.e. the mesh is not a tensor-product grid.
    """
    lines = [_lines(X[:, a], comm) for a in range(3)]
    idx = np.stack([np.searchsorted(lines[a], np.round(X[:, a] / _TOL) * _TOL - 0.5 * _TOL)
                    for a in range(3)], axis=1)
    ncomp = comm.allreduce(int(comp.max(initial=-1)), op=MPI.MAX) + 1
    n_global = comm.allreduce(len(comp))
    expected = int(np.prod([len(x) for x in lines])) * ncomp
    if n_global != expected:
        raise LatticeError(
            f"the {n_global} displacement dofs are not a tensor-product lattice "
            f"({' x '.join(str(len(x)) for x in lines)} coordinate lines x {ncomp} "
            f"components = {expected})")
    return Level(idx, comp.astype(np.int64), lines)


def _coarse_numbers(fine: Level, comm):
    """Coarse dofs (the fine dofs on even lines, owned where the fine one is) and a
    global table (I, J, K, c) -> coarse global number."""
    on = np.all(fine.idx % 2 == 0, axis=1)
    cidx, ccomp = fine.idx[on] // 2, fine.comp[on]
    lines = [x[::2] for x in fine.lines]
    dims = [len(x) for x in lines]
    ncomp = comm.allreduce(int(fine.comp.max(initial=-1)), op=MPI.MAX) + 1
    start = comm.exscan(len(ccomp)) or 0
    key = ((cidx[:, 0] * dims[1] + cidx[:, 1]) * dims[2] + cidx[:, 2]) * ncomp + ccomp
    table = np.full(int(np.prod(dims)) * ncomp, -1, dtype=np.int64)
    table[np.concatenate(comm.allgather(key))] = np.concatenate(
        comm.allgather(np.arange(start, start + len(ccomp))))
    return Level(cidx, ccomp, lines), table, ncomp


def _axis_weights(level: Level, a: int):
    """Per fine dof along axis a: the coarse lines below/above and their weights."""
    x, i = level.lines[a], level.idx[:, a]
    odd = i % 2 == 1
    lo, hi = i // 2, (i + odd) // 2
    left = x[np.maximum(i - odd, 0)]
    right = x[np.minimum(i + odd, len(x) - 1)]
    w_hi = np.where(odd, (x[i] - left) / np.where(odd, right - left, 1.0), 0.0)
    return (lo, 1.0 - w_hi), (hi, w_hi)


def prolongation(fine: Level, comm):
    """The prolongation matrix (fine owned rows × coarse columns) and the coarse level."""
    coarse, table, ncomp = _coarse_numbers(fine, comm)
    dims = coarse.dims
    n = len(fine.comp)
    per_axis = [_axis_weights(fine, a) for a in range(3)]
    cols = np.zeros((n, 8), dtype=np.int64)
    vals = np.zeros((n, 8))
    for corner in range(8):
        (ix, wx), (iy, wy), (iz, wz) = (per_axis[a][(corner >> a) & 1] for a in range(3))
        key = ((ix * dims[1] + iy) * dims[2] + iz) * ncomp + fine.comp
        cols[:, corner] = table[key]
        vals[:, corner] = wx * wy * wz
    keep = vals > 1e-14
    order = np.argsort(np.where(keep, cols, np.iinfo(np.int64).max), axis=1)
    cols = np.take_along_axis(cols, order, axis=1)
    vals = np.take_along_axis(vals, order, axis=1)
    keep = np.take_along_axis(keep, order, axis=1)
    indptr = np.concatenate([[0], np.cumsum(keep.sum(axis=1))])
    nc = len(coarse.comp)
    P = PETSc.Mat().createAIJ(((n, PETSc.DECIDE), (nc, PETSc.DECIDE)),
                              csr=(indptr.astype(PETSc.IntType),
                                   cols[keep].astype(PETSc.IntType), vals[keep]), comm=comm)
    P.assemble()
    return P, coarse


def hierarchy(X: np.ndarray, comp: np.ndarray, comm, max_levels: int = 10,
              min_intervals: int = 2):
    """Levels and prolongations from the finest level's owned dofs down.

    Coarsens while every axis has an even number of intervals (at least
    2 * ``min_intervals``).  Returns (levels fine first, prolongations fine first): the
    prolongation ``Ps[l]`` maps ``levels[l + 1]`` to ``levels[l]``.
    """
    levels, Ps = [fine_level(X, comp, comm)], []
    while len(levels) < max_levels and levels[-1].coarsenable(min_intervals):
        P, coarse = prolongation(levels[-1], comm)
        levels.append(coarse)
        Ps.append(P)
    return levels, Ps


def column_subdomains(level: Level, comm) -> list:
    """One IS per vertical column of nodes (its owned dofs, global numbers of the level)."""
    start = comm.exscan(len(level.comp)) or 0
    key = level.idx[:, 0] * level.dims[1] + level.idx[:, 1]
    order = np.argsort(key, kind="stable")
    cuts = np.nonzero(np.diff(key[order]))[0] + 1
    return [PETSc.IS().createGeneral((np.sort(g) + start).astype(PETSc.IntType),
                                     comm=PETSc.COMM_SELF)
            for g in np.split(order, cuts) if len(g)]


def configure_options(opts, q: str, smoothing_steps: int = 2):
    """The PCMG options under prefix ``q`` (levels and smoothers are set by LatticeMG)."""
    opts[q + "ksp_type"] = "preonly"
    opts[q + "pc_type"] = "mg"
    opts[q + "pc_mg_galerkin"] = "both"
    opts[q + "pc_mg_type"] = "multiplicative"
    opts[q + "mg_levels_ksp_type"] = "chebyshev"
    opts[q + "mg_levels_ksp_max_it"] = smoothing_steps
    opts[q + "mg_levels_esteig_ksp_type"] = "cg"
    opts[q + "mg_levels_sub_ksp_type"] = "preonly"
    opts[q + "mg_levels_sub_pc_type"] = "lu"
    opts[q + "mg_coarse_ksp_type"] = "preonly"
    opts[q + "mg_coarse_pc_type"] = "lu"
    opts[q + "mg_coarse_pc_factor_mat_solver_type"] = "mumps"


class LatticeMG:
    """Puts the lattice multigrid on the displacement KSP once the operators exist.

    PCFieldSplit makes its sub-KSPs when it is first set up, so the levels, the
    prolongations and the column smoothers go in at the first Jacobian (``attach``).
    """

    def __init__(self, X: np.ndarray, comp: np.ndarray, comm, split: int | None,
                 columns: bool = True):
        self.levels, self.Ps = hierarchy(X, comp, comm)
        self.comm, self.split = comm, split  # split: the u block's place in the fieldsplit
        self.columns = columns  # False: the smoother the options give (for comparisons)
        self.attached = False

    @property
    def num_levels(self) -> int:
        return len(self.levels)

    def attach(self, ksp: PETSc.KSP, A: PETSc.Mat, P: PETSc.Mat) -> None:
        if self.attached:
            return
        ksp.setOperators(A, P)
        sub = ksp
        if self.split is not None:
            pc = ksp.getPC()
            pc.setUp()  # makes the sub-KSPs (their own set-up waits for the first solve)
            sub = pc.getFieldSplitSubKSP()[self.split]
        mg = sub.getPC()
        mg.setType("mg")
        mg.setMGLevels(self.num_levels)
        for k, Pk in enumerate(reversed(self.Ps)):  # PCMG: level 0 is the coarsest
            mg.setMGInterpolation(k + 1, Pk)
        for k, level in enumerate(reversed(self.levels[:-1]) if self.columns else ()):
            spc = mg.getMGSmoother(k + 1).getPC()
            spc.setType("asm")
            spc.setASMType(PETSc.PC.ASMType.BASIC)  # symmetric block Jacobi
            spc.setASMOverlap(0)
            sets = column_subdomains(level, self.comm)
            spc.setASMLocalSubdomains(len(sets), sets)
        sub.setFromOptions()
        self.attached = True

    def destroy(self):
        for P in self.Ps:
            P.destroy()
        self.Ps = []
