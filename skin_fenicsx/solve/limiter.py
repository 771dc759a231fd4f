"""Algebraic flux correction of the heat equation (``physics.heat_limiter: afc``).

Backward Euler keeps the discrete maximum principle when the heat rows of the Newton
matrix form an M-matrix.  On flat cells (the 0.02 mm stratum corneum under 0.5 mm
in-plane cells) Gauss quadrature gives positive off-diagonal entries, and a node next
to the hot patch is pulled below the data (docs/stability.md).  The correction here
works on the assembled matrix, so it serves hexahedra and tetrahedra alike:

* **Low order.**  With A the heat-heat block of the Jacobian (assembled without
  boundary conditions, at the start of each Newton solve) and S = (A + Aᵀ)/2, every
  pair i ≠ j with s_ij > 0 gets the artificial diffusion d_ij = s_ij: the residual row
  i gains Σ_j d_ij (ϑ_i − ϑ_j).  The matrix A + D has no positive off-diagonal entry
  and the same row sums as A, so the low-order scheme satisfies the maximum principle.
* **Limited antidiffusion.**  The fluxes f_ij = d_ij (ϑ_i − ϑ_j) = −f_ji take the
  diffusion back, each scaled by α_ij ∈ [0, 1] (Zalesak's limiter as used for
  diffusion by Kuzmin, Shashkov and Svyatskiy, J. Comput. Phys. 228 (2009) 3448–3463):
  P_i^± = Σ_j max/min(0, f_ij), Q_i^± = q_i (ϑ_i^max/min − ϑ_i) with ϑ_i^max/min the
  extremes over the nodes row i couples and q_i = Σ_j |s_ij|, R_i^± = min(1, Q_i^±/P_i^±),
  and α_ij = min(R_i^+, R_j^−) if f_ij > 0, else min(R_i^−, R_j^+).  The residual row
  i is that of the Galerkin scheme plus Σ_j (1 − α_ij) f_ij.

At a node that is a local maximum every flux into it is positive and Q_i^+ = 0, so
the row is the low-order one and the node cannot rise above its data (likewise for a
minimum): the maximum principle holds whatever the cell shapes.  Where the fluxes
into a node are within its local bounds α = 1 and the Galerkin scheme is untouched
(on a monotone profile whose differences vary by less than q_i/d_i).  α_ij = α_ji, so
the correction conserves heat.

The Jacobian gains the low-order diffusion weighted with the current 1 − α (the
limiter's own derivative is left out).  With α free at every iterate the iteration
cycles between limiter states at large Δt; here α may only fall within a Newton
solve, from its first iterate on, so it settles and Newton then has the exact
Jacobian.  The maximum principle still holds: a smaller α only adds low-order
diffusion.  Dirichlet rows are left alone; columns of Dirichlet nodes get nothing in
the Jacobian (dolfinx zeroes them) and the correction is lifted like the Galerkin
rows.  ``low_order`` is the scheme with α = 0: linear, and with the exact Jacobian.

Nothing here reads a config; :class:`HeatLimiter` is built by the problem and driven
by :class:`skin_fenicsx.solve.newton.NewtonSolver`.
"""

from __future__ import annotations

import numpy as np
import dolfinx.fem.petsc as fem_petsc
from petsc4py import PETSc

__all__ = ["HeatLimiter", "low_order", "bound_factors", "limited_alpha", "correction"]


def low_order(indptr, cols, vals, row0: int):
    """The low-order couplings of the symmetric block S in CSR (local rows, global
    columns; ``row0`` the first row's global index).

    Returns ``(rows, off, d, l)``: the local row of each entry, the mask of the
    off-diagonal entries, the artificial diffusion d_ij = max(s_ij, 0) and the
    low-order coupling magnitude |l_ij| = max(−s_ij, 0), both zero on the diagonal.
    """
    rows = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
    off = cols != rows + row0
    d = np.where(off, np.maximum(vals, 0.0), 0.0)
    l_abs = np.where(off, np.maximum(-vals, 0.0), 0.0)
    return rows, off, d, l_abs


def bound_factors(rows, n: int, d, l_abs, T_i, T_j):
    """Zalesak's nodal factors R^+ and R^- (length ``n``) and the raw fluxes f_ij.

    ``T_i`` and ``T_j`` are ϑ at the row and column node of every entry; ``rows`` is
    sorted.
    """
    f = d * (T_i - T_j)
    P_plus = np.bincount(rows, np.maximum(f, 0.0), minlength=n)
    P_minus = np.bincount(rows, np.minimum(f, 0.0), minlength=n)
    # local bounds: the extreme ϑ among the node's couplings (Zalesak), weighted with its
    # coupling strength q_i = Σ_j |s_ij|
    q = np.bincount(rows, l_abs + d, minlength=n)
    T_own = np.zeros(n)
    T_own[rows] = T_i
    # rows are sorted (CSR order): reduce each row's run of entries
    hi, lo = np.full(n, -np.inf), np.full(n, np.inf)
    if len(rows):
        starts = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
        hi[rows[starts]] = np.maximum.reduceat(T_j, starts)
        lo[rows[starts]] = np.minimum.reduceat(T_j, starts)
    Q_plus = q * np.maximum(hi - T_own, 0.0)
    Q_minus = q * np.minimum(lo - T_own, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        R_plus = np.where(P_plus > 0.0, np.minimum(1.0, Q_plus / P_plus), 1.0)
        R_minus = np.where(P_minus < 0.0, np.minimum(1.0, Q_minus / P_minus), 1.0)
    return R_plus, R_minus, f


def limited_alpha(f, R_plus_i, R_minus_i, R_plus_j, R_minus_j):
    """α_ij (= α_ji) of every entry; the R arguments are the factors at the row node
    (``_i``) and column node (``_j``) of every entry."""
    # f = 0 (ϑ_i = ϑ_j) moves nothing; its α, which weights the Jacobian, is the
    # smallest of the four factors, the same seen from either node
    return np.where(f > 0.0, np.minimum(R_plus_i, R_minus_j),
                    np.where(f < 0.0, np.minimum(R_minus_i, R_plus_j),
                             np.minimum(np.minimum(R_plus_i, R_minus_i),
                                        np.minimum(R_plus_j, R_minus_j))))


def correction(rows, n: int, alpha, f):
    """The residual correction Σ_j (1 − α_ij) f_ij of each row (length ``n``)."""
    return np.bincount(rows, (1.0 - alpha) * f, minlength=n)


class HeatLimiter:
    """Algebraic flux correction on the ϑ rows of a Newton solver's system.

    Parameters
    ----------
    J_form
        The compiled Jacobian form of the whole state (assembled here without
        boundary conditions).
    T_owned
        Local indices (into the state's owned dofs) of the owned ϑ dofs.
    row_start
        Global index of the first owned dof of the state vector.
    dirichlet
        Local indices of the state's Dirichlet dofs (any field; ghosts allowed).
    comm
        The communicator.
    """

    def __init__(self, J_form, T_owned, row_start: int, dirichlet, comm, mode: str = "afc"):
        self.comm, self.mode = comm, mode
        self.J_form = J_form
        self.T_owned = np.asarray(T_owned, dtype=np.int64)
        self.n = len(self.T_owned)
        self.global_T = (row_start + self.T_owned).astype(PETSc.IntType)
        self.is_T = PETSc.IS().createGeneral(self.global_T, comm=comm)
        self.bc_row = np.isin(self.T_owned, np.asarray(dirichlet, dtype=np.int64))
        self.A = fem_petsc.create_matrix(J_form)
        self._parts = None  # per-solve data (:meth:`refresh`)
        self._last = None  # (ϑ, α) of the last residual, for the Jacobian at that state

    # ------------------------------------------------------------------ set-up
    def refresh(self):
        """Assemble the Jacobian at the current state and take the low-order couplings
        of its ϑ block (called at the start of every Newton solve)."""
        self.A.zeroEntries()
        fem_petsc.assemble_matrix(self.A, self.J_form)
        self.A.assemble()
        block = self.A.createSubMatrix(self.is_T, self.is_T)
        S = PETSc.Mat()
        block.transpose(S)  # a new matrix: with no argument petsc4py transposes in place
        S.axpy(1.0, block, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        S.scale(0.5)
        indptr, cols, vals = S.getValuesCSR()
        row0 = S.getOwnershipRange()[0]
        rows, off, d, l_abs = low_order(indptr, cols, vals, row0)
        keep = off & ((d > 0.0) | (l_abs > 0.0))
        self._destroy_parts()
        self._floor, self._evals, self._last = None, 0, None
        uniq, pos = np.unique(cols[keep], return_inverse=True)
        tmpl = S.createVecRight()
        seq = PETSc.Vec().createSeq(len(uniq), comm=PETSc.COMM_SELF)
        is_from = PETSc.IS().createGeneral(uniq.astype(PETSc.IntType), comm=PETSc.COMM_SELF)
        scatter = PETSc.Scatter().create(tmpl, is_from, seq, None)
        self._parts = dict(rows=rows[keep], d=d[keep], l=l_abs[keep], pos=pos, tmpl=tmpl,
                           seq=seq, is_from=is_from, scatter=scatter)
        # the state's global index (and Dirichlet flag) of every column node
        self._parts["col_global"] = np.rint(self._gather(self.global_T.astype(float))) \
            .astype(PETSc.IntType)
        self._parts["col_bc"] = self._gather(self.bc_row.astype(float)) > 0.5
        for mat in (block, S):
            mat.destroy()

    def _gather(self, owned: np.ndarray) -> np.ndarray:
        """Values of an owned ϑ-row array at every column node of the kept entries."""
        p = self._parts
        p["tmpl"].array[:] = owned
        p["scatter"].scatter(p["tmpl"], p["seq"], addv=PETSc.InsertMode.INSERT,
                             mode=PETSc.ScatterMode.FORWARD)
        return p["seq"].array[p["pos"]].copy()

    # -------------------------------------------------------------- callbacks
    def _alpha(self, x, update: bool = True):
        p = self._parts
        T = x.getArray(readonly=True)[self.T_owned].copy()  # SNES locks x
        T_i, T_j = T[p["rows"]], self._gather(T)
        if self.mode == "low_order":  # α = 0: the linear low-order scheme
            f = p["d"] * (T_i - T_j)
            alpha = np.zeros_like(f)
            return alpha, correction(p["rows"], self.n, alpha, f)
        R_plus, R_minus, f = bound_factors(p["rows"], self.n, p["d"], p["l"], T_i, T_j)
        # a Dirichlet node keeps its data whatever flows in: it sets no bound, else the
        # hot patch (the largest ϑ) would veto every antidiffusive flux to its neighbours
        R_plus[self.bc_row], R_minus[self.bc_row] = 1.0, 1.0
        alpha = limited_alpha(f, R_plus[p["rows"]], R_minus[p["rows"]], self._gather(R_plus),
                              self._gather(R_minus))
        # α may only fall within a Newton solve, from its first iterate on (the start
        # state is a prediction): the iteration cannot cycle between limiter states,
        # and once α settles Newton has the exact Jacobian
        if self._floor is not None:
            alpha = np.minimum(alpha, self._floor)
        if update:
            self._evals += 1
            if self._evals > 1:
                self._floor = alpha
        return alpha, correction(p["rows"], self.n, alpha, f)

    def add_residual(self, x, b):
        """b += Σ_j (1 − α_ij) f_ij on the owned ϑ rows that are not Dirichlet rows.

        ``b`` must hold x − g in its Dirichlet rows (dolfinx's ``set_bc`` with scale −1):
        the correction is lifted like the Galerkin rows, by its coupling to the Dirichlet
        columns times g − x there, which the Jacobian leaves out, so that Newton meets
        changed Dirichlet data in one step as it does without the limiter.
        """
        p = self._parts
        alpha, g = self._alpha(x)
        self._last = (x.getArray(readonly=True)[self.T_owned].copy(), alpha)
        lift = np.where(p["col_bc"], self._gather(b.getArray(readonly=True)[self.T_owned]), 0.0)
        g += correction(p["rows"], self.n, alpha, p["d"] * lift)
        g[self.bc_row] = 0.0
        with b.localForm() as local:  # owned entries first
            local.array[self.T_owned] += g

    def add_jacobian(self, x, A):
        """A += the low-order diffusion weighted with 1 − α (at the current state) on the
        ϑ rows that are not Dirichlet rows; A must be assembled again after."""
        p = self._parts
        T = x.getArray(readonly=True)[self.T_owned]
        if self._last is not None and np.array_equal(self._last[0], T):
            alpha = self._last[1]  # SNES evaluates the Jacobian where it just took F
        else:
            alpha, _ = self._alpha(x, update=False)
        w = (1.0 - alpha) * p["d"]
        rows_ok = ~self.bc_row[p["rows"]]
        diag = np.bincount(p["rows"], np.where(rows_ok, w, 0.0), minlength=self.n)
        off = rows_ok & ~p["col_bc"] & (w != 0.0)
        # CSR over the owned rows of the state: each ϑ row its diagonal and off-diagonals
        n_rows = A.getLocalSize()[0]
        count = np.bincount(self.T_owned, minlength=n_rows) + \
            np.bincount(self.T_owned[p["rows"][off]], minlength=n_rows)
        indptr = np.concatenate([[0], np.cumsum(count)]).astype(PETSc.IntType)
        order = np.argsort(np.concatenate([self.T_owned, self.T_owned[p["rows"][off]]]),
                           kind="stable")
        cols = np.concatenate([self.global_T, p["col_global"][off]])[order]
        vals = np.concatenate([diag, -w[off]])[order]
        A.setValuesCSR(indptr, cols.astype(PETSc.IntType), vals,
                       addv=PETSc.InsertMode.ADD_VALUES)

    def _destroy_parts(self):
        if self._parts:
            for key in ("tmpl", "seq", "is_from", "scatter"):
                self._parts[key].destroy()
        self._parts = None

    def destroy(self):
        self._destroy_parts()
        self.is_T.destroy()
        self.A.destroy()
