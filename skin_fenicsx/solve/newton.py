"""The nonlinear solver: PETSc SNES with per-field convergence tests.

Nothing here reads YAML or writes files.  Every Newton solve checks its converged
reason; the time loop that calls it is :mod:`skin_fenicsx.solve.stepping`.
"""

from __future__ import annotations

import itertools
import math
import time as _time
from dataclasses import dataclass, field

import numpy as np
from dolfinx import fem
import dolfinx.fem.petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from .. import compat
from . import linsolve
from .limiter import HeatLimiter
from .stepping import point_minimum

__all__ = ["NewtonResult", "NewtonSolver", "DomainGuard"]

_counter = itertools.count()
_EPS = float(np.finfo(float).eps)
_REASONS = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items()
            if isinstance(v, int)}


@dataclass
class NewtonResult:
    converged: bool
    iterations: int
    linear_iterations: int
    reason: str
    history: list = field(default_factory=list)  # [{field: residual norm}] per iteration
    assemble_time: float = 0.0
    solve_time: float = 0.0  # the rest of the wall time, set-up included
    setup_time: float = 0.0  # preconditioner set-ups (factorisations, multigrid levels)
    pc_setups: int = 0  # factorisations / preconditioner set-ups during this solve
    retried: bool = False  # a stale preconditioner failed; solved again with a fresh one
    shortened: int = 0  # Newton steps the domain guard shortened


class DomainGuard:
    """Keeps Newton's iterates where the free energy is defined: J = det F > 0.

    A line-search pre-check (SNESLineSearchSetPreCheck): the step y of the iterate x
    (x_new = x − λ y) is halved until the smallest J over the quadrature points of x_new
    exceeds ``fraction`` times that of x, at most ``max_halvings`` times.  ln J of an
    inverted point would make the residual NaN and the step a cutback; with the guard
    the Newton iteration goes on, damped, from a state in the domain.  ``fraction`` > 0
    also keeps a single step from compressing the most compressed point by more than
    1/fraction.

    Parameters
    ----------
    w
        The state Function (the Newton iterate is copied into it to evaluate J).
    det_F
        UFL expression of J in terms of ``w``.
    degree
        The quadrature degree of the points where J is checked.
    fraction
        The factor on the current smallest J.
    """

    def __init__(self, w, det_F, degree: int, fraction: float, max_halvings: int = 30):
        mesh = w.function_space.mesh
        pts = compat.quadrature_points(compat.cell_name(mesh), degree)
        self.expr = fem.Expression(det_F, pts)
        self.mesh, self.fraction, self.max_halvings = mesh, fraction, max_halvings
        self.wvec = compat.petsc_vec(w)
        self.trial = self.wvec.duplicate()
        self.shortened = 0

    def min_J(self, x) -> float:
        """The smallest J over the quadrature points for the state vector ``x``."""
        x.copy(self.wvec)
        self.wvec.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        return point_minimum(self.expr, self.mesh)

    def precheck(self, x, y, *args) -> bool:
        """Shorten ``y`` in place; True when it did."""
        floor = self.fraction * self.min_J(x)
        lam = 1.0
        for _ in range(self.max_halvings):
            x.copy(self.trial)
            self.trial.axpy(-lam, y)
            if self.min_J(self.trial) > floor:
                break
            lam *= 0.5
        x.copy(self.wvec)
        if lam == 1.0:
            return False
        y.scale(lam)
        self.shortened += 1
        return True

    def destroy(self):
        self.trial.destroy()


class NewtonSolver:
    """SNES (newtonls) on F(w) = 0 with blockwise convergence tests.

    The test is per field: ‖R_f‖ <= max(atol_f, rtol ‖R_f⁰‖) for every field f, because
    the mechanical (N) and thermal (N mm/s) residuals differ by orders of magnitude.
    A field also counts as converged when its Newton update is at round-off relative to
    its state (:meth:`_stationary`): its residual then cannot fall any further.

    The linear stack comes from :mod:`skin_fenicsx.solve.linsolve` (``settings.linear``).  With
    ``settings.reuse`` the preconditioner (LU factors or the AMG set-up) is kept across
    Newton iterations and time steps while the Jacobian itself is assembled afresh
    every iteration, so Newton keeps its convergence; it is rebuilt at the next Jacobian
    after a linear solve that needed more than ``settings.refresh_its`` iterations, and
    a Newton solve that fails on a stale preconditioner is repeated once with a fresh one.
    With ``settings.lag_jacobian`` too (modified Newton) the Jacobian is not reassembled
    between refreshes, and a refresh follows an iteration in which some unconverged
    field's residual fell by less than the factor ``settings.lag_rate``.  The per-field
    test below decides convergence in every mode.
    """

    #: A field whose Newton update is at most this many ε times its state is converged.
    STATIONARY = 10.0

    def __init__(self, residual, jacobian, w, bcs, blocks: dict, settings, comm=None,
                 det_F=None, degree: int = 2, limiter_dofs=None):
        self.w, self.bcs, self.settings = w, bcs, settings
        self.comm = comm or w.function_space.mesh.comm
        self.F_form, self.J_form = fem.form(residual), fem.form(jacobian)
        self.blocks = blocks
        self.atol = {"u": settings.atol_u, "T": settings.atol_T}
        self.b = fem_petsc.create_vector(self.F_form)
        self.A = fem_petsc.create_matrix(self.J_form)
        self.wvec = compat.petsc_vec(w)
        self.x = self.wvec.copy()
        self.prefix = f"skin{next(_counter)}_"
        self.snes = PETSc.SNES().create(self.comm)
        self.snes.setOptionsPrefix(self.prefix)
        # algebraic flux correction of the ϑ rows (physics.heat_limiter): (owned ϑ dofs,
        # first global row, Dirichlet dofs, mode) from SkinProblem.limiter_dofs
        self.limiter = None if limiter_dofs is None else \
            HeatLimiter(self.J_form, *limiter_dofs[:3], comm=self.comm, mode=limiter_dofs[3])
        self._configure()
        self.snes.setFunction(self._residual, self.b)
        # With reuse the preconditioner is built from its own copy P of the Jacobian,
        # updated only on a refresh: PCSetUp skips the set-up while P is unchanged.
        self.P = None
        if self.reuse and not self.lag:  # P gets A's pattern (one extra assembly at set-up)
            fem_petsc.assemble_matrix(self.A, self.J_form, bcs=self.bcs)
            self.A.assemble()
            self.P = self.A.duplicate(copy=False)
        self.snes.setJacobian(self._jacobian, self.A, self.P)
        self.snes.setConvergenceTest(self._converged)
        fraction = settings.domain_fraction
        self.guard = DomainGuard(w, det_F, degree, fraction) \
            if det_F is not None and fraction > 0 else None
        if self.guard is not None:
            self.snes.setLineSearchPreCheck(self.guard.precheck)
        self._timers = [0.0, 0.0]
        self._pc_setups = 0
        self._cycle = [0.0, 0]  # cost rule: solve time and solves since the last rebuild
        self._stamp()

    def _configure(self):
        s = self.settings
        opts = PETSc.Options()
        p = self.prefix
        before = set(opts.getAll())
        opts[p + "snes_type"] = "newtonls"
        opts[p + "snes_linesearch_type"] = s.linesearch
        opts[p + "snes_max_it"] = s.max_it
        self._keep = linsolve.configure(self.snes, s, p, self.w.function_space, self.blocks,
                                        self.A)
        self.reuse = bool(s.reuse)
        # KSPSolve scales a diagonally scaled system (blocks: amg) before its set-up
        self._timed_setup = not (s.linear == "fieldsplit" and s.blocks == "amg")
        self.lag = self.reuse and bool(s.lag_jacobian)  # modified Newton
        self._fresh = True  # the next Jacobian evaluation rebuilds the preconditioner
        self.snes.setFromOptions()
        self.snes.getKSP().setFromOptions()
        # PETSc 3.18 holds at most 512 options: keep ours out of the database between
        # solves and put them back for each solve (MUMPS reads its own at factorisation).
        mine = {k: v for k, v in opts.getAll().items() if k not in before}
        self._options = mine
        self._set_options(False)

    def _set_options(self, on: bool):
        opts = PETSc.Options()
        for key, value in self._options.items():
            if on:
                opts[key] = value
            else:
                opts.delValue(key)

    # -------------------------------------------------------------- callbacks
    def _residual(self, snes, x, b):
        t0 = _time.perf_counter()
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        x.copy(self.wvec)
        self.wvec.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        with b.localForm() as bl:
            bl.set(0.0)
        fem_petsc.assemble_vector(b, self.F_form)
        compat.apply_lifting(b, [self.J_form], [self.bcs], [x], -1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        compat.set_bc(b, self.bcs, x, -1.0)
        if self.limiter is not None:
            self.limiter.add_residual(x, b)
        self._timers[0] += _time.perf_counter() - t0

    def _jacobian(self, snes, x, A, P):
        if self.lag and not self._fresh:
            return  # A unchanged: PCSetUp keeps the factors (modified Newton)
        t0 = _time.perf_counter()
        A.zeroEntries()
        fem_petsc.assemble_matrix(A, self.J_form, bcs=self.bcs)
        A.assemble()
        if self.limiter is not None:
            self.limiter.add_jacobian(x, A)
            A.assemble()
        self._timers[0] += _time.perf_counter() - t0
        if self._fresh or not self.reuse:
            if self.reuse and not self.lag:
                A.copy(P, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            self._pc_setups += 1
            self._fresh = False
            self._cycle = [0.0, 0]
            for obj in self._keep:  # multigrid: its levels go in at the first Jacobian
                if hasattr(obj, "attach"):
                    obj.attach(snes.getKSP(), A, P)
            if self._timed_setup:  # set up now, to time it apart from the solves
                t0 = _time.perf_counter()
                ksp = snes.getKSP()
                ksp.setOperators(A, P)
                ksp.setUp()
                ksp.setUpOnBlocks()
                pc = ksp.getPC()
                if pc.getType() == "fieldsplit":  # its blocks set up lazily otherwise
                    for sub in pc.getFieldSplitSubKSP():
                        sub.setUp()
                self._timers[1] += _time.perf_counter() - t0

    def _refresh_due(self, its: int) -> bool:
        """Whether the kept preconditioner should be rebuilt after the last linear solve.

        ``refresh: its``: the solve needed more than ``refresh_its`` iterations.
        ``refresh: cost``: the solve (measured wall time, assembly excluded, slowest rank)
        took longer than the mean cost per solve of the current cycle, i.e. the last
        rebuild plus all solves since, divided by their number.  Rebuilding when the
        marginal cost of a stale solve exceeds the running mean minimises the mean cost
        per solve when the iterations grow as the factors age (the renewal rule), and it
        adapts itself to the measured cost of a factorisation against a triangular solve.
        """
        s = self.settings
        if s.refresh == "its":
            return its > s.refresh_its
        now = _time.perf_counter()
        t_solve = (now - self._mark) - (self._timers[0] - self._mark_asm)
        t_solve = self.comm.allreduce(t_solve, op=MPI.MAX)  # one decision on every rank
        self._cycle[0] += max(t_solve, 0.0)
        self._cycle[1] += 1
        return self._cycle[1] > 1 and t_solve > self._cycle[0] / self._cycle[1]

    def _stamp(self):
        """Start of a Newton iteration's work (for the cost rule of the refresh)."""
        self._mark, self._mark_asm = _time.perf_counter(), self._timers[0]

    def refresh_preconditioner(self):
        """Rebuild the preconditioner at the next Jacobian evaluation (reuse mode)."""
        self._fresh = True

    def block_norms(self, vec) -> dict:
        arr = vec.getArray(readonly=True)
        local = {k: float(np.dot(arr[idx], arr[idx])) for k, idx in self.blocks.items()}
        return {k: math.sqrt(self.comm.allreduce(v, op=MPI.SUM)) for k, v in local.items()}

    def _converged(self, snes, it, norms):
        try:
            return self._test(snes, it, norms)
        finally:
            self._stamp()

    def _test(self, snes, it, norms):
        _, _, fnorm = norms
        if not math.isfinite(fnorm):
            return PETSc.SNES.ConvergedReason.DIVERGED_FNORM_NAN
        r = self.block_norms(snes.getFunction()[0])
        self.history.append(r)
        if it == 0:
            self._r0 = r
        s = self.settings
        done = {k: r[k] <= max(self.atol[k], s.rtol * self._r0[k]) for k in r}
        if it > 0 and self.reuse:
            self._maybe_refresh(snes.getKSP(), r, done)
        stationary = [] if it == 0 or all(done.values()) else self._stationary(snes, done)
        if all(done[k] or k in stationary for k in r):
            if it == 0:
                return PETSc.SNES.ConvergedReason.CONVERGED_FNORM_ABS
            if stationary:
                return PETSc.SNES.ConvergedReason.CONVERGED_SNORM_RELATIVE
            return PETSc.SNES.ConvergedReason.CONVERGED_FNORM_RELATIVE
        if it >= s.max_it:
            return PETSc.SNES.ConvergedReason.DIVERGED_MAX_IT
        return PETSc.SNES.ConvergedReason.ITERATING

    def _stationary(self, snes, done: dict) -> list:
        """The fields not converged by their residual whose last Newton update is at
        round-off relative to their state: ‖δw_f‖ <= ``STATIONARY`` ε ‖w_f‖.

        Such a field cannot change any more in floating point, and its residual is at
        the round-off level of its evaluation (‖R_f‖ ≲ ‖J‖ ‖δw‖ ≈ ‖J‖ ε ‖w_f‖).  That
        level can exceed both ``atol_f`` and ``rtol ‖R_f⁰‖``: the capacity term
        c_F (ϑ − ϑ_n)/Δt of the thermal residual is evaluated from temperatures of
        ~310 K that carry an absolute round-off of ε ϑ, so its floor grows like 1/Δt
        (~1.5e-16/Δt N mm/s on the erfc verification mesh, above atol_T = 1e-11 for
        Δt below ~1e-5 s).  Without this test such steps end in DIVERGED_MAX_IT.
        """
        open_ = [k for k, ok in done.items() if not ok]
        dw = self.block_norms(snes.getSolutionUpdate())
        w = self.block_norms(snes.getSolution())
        # a zero update is a linear solve that did nothing (a Krylov method stopped at
        # its first iterate), not a converged field
        return [k for k in open_ if 0.0 < dw[k] <= self.STATIONARY * _EPS * w[k]]

    def _maybe_refresh(self, ksp, r: dict, done: dict) -> None:
        """Reuse mode: mark the kept preconditioner for a rebuild after a failed or costly
        linear solve, or (modified Newton) when an unconverged field contracts too slowly."""
        if ksp.getConvergedReason() < 0 or self._refresh_due(ksp.getIterationNumber()):
            self.refresh_preconditioner()
        if self.lag:
            prev = self.history[-2]
            if any(not done[k] and r[k] > self.settings.lag_rate * prev[k] for k in r):
                self.refresh_preconditioner()

    # ------------------------------------------------------------------ solve
    def solve(self) -> NewtonResult:
        """Solve from the current state of ``w``; ``w`` holds the last iterate after."""
        self._timers = [0.0, 0.0]
        self._pc_setups = 0
        if self.guard is not None:
            self.guard.shortened = 0
        t0 = _time.perf_counter()
        if self.limiter is not None:  # its couplings at the state Newton starts from
            self.limiter.refresh()
            self._timers[0] += _time.perf_counter() - t0
        stale = self.reuse and not self._fresh
        self._set_options(True)
        try:
            reason, its, lin = self._solve_once()
            retried = False
            if reason <= 0 and stale:  # maybe the kept preconditioner: once more, fresh
                self.refresh_preconditioner()
                retried = True
                reason, its2, lin2 = self._solve_once()
                its, lin = its + its2, lin + lin2
        finally:
            self._set_options(False)
        total = _time.perf_counter() - t0
        self.x.copy(self.wvec)
        self.wvec.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        return NewtonResult(converged=reason > 0, iterations=its, linear_iterations=lin,
                            reason=_REASONS.get(reason, str(reason)), history=self.history,
                            assemble_time=self._timers[0],
                            solve_time=max(0.0, total - self._timers[0]),
                            setup_time=self._timers[1],
                            pc_setups=self._pc_setups, retried=retried,
                            shortened=0 if self.guard is None else self.guard.shortened)

    def _solve_once(self):
        self.history = []
        self.wvec.copy(self.x)
        try:
            self.snes.solve(None, self.x)
            reason = self.snes.getConvergedReason()
        except PETSc.Error:  # a failed factorisation or NaN inside PETSc
            reason = PETSc.SNES.ConvergedReason.DIVERGED_FUNCTION_DOMAIN
            self.refresh_preconditioner()
        return (reason, self.snes.getIterationNumber(),
                self.snes.getLinearSolveIterations())

    def destroy(self):
        if self.guard is not None:
            self.guard.destroy()
        for obj in (self.snes, self.A, self.P, self.b, self.x, self.limiter, *self._keep):
            if obj is not None:
                obj.destroy()
