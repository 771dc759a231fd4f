"""The time loop: backward Euler or BDF2 steps that land on every breakpoint.

The stepper restores the last good state and halves Δt after a failed Newton solve, a
NaN/Inf residual or an inverted element (J <= 0 at a quadrature point), and stops with
:class:`ConvergenceFailure` naming time, step and reason when it cannot go on.  With a
tolerance (``time.tol_T``, ``time.tol_u``) every step's local error is estimated
(:mod:`skin_fenicsx.solve.timescheme`): a step over the tolerance is rejected and retried
smaller, and the next step size follows the estimate.  Outputs,
statistics, checkpoints and monitors are observers (:mod:`skin_fenicsx.output.observers`),
called at fixed points of every step.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from .. import compat
from .timescheme import ErrorEstimator, next_step

__all__ = ["ConvergenceFailure", "StepRecord", "TimeStepper", "min_jacobian", "point_minimum"]


def point_minimum(expr, mesh) -> float:
    """Global minimum of a compiled ``fem.Expression`` over its points in every cell
    (−inf where a value is NaN)."""
    n = mesh.topology.index_map(mesh.topology.dim).size_local
    vals = compat.expression_eval(expr, mesh, np.arange(n, dtype=np.int32))
    local = float(np.min(vals)) if vals.size else math.inf
    local = -math.inf if math.isnan(local) else local
    return mesh.comm.allreduce(local, op=MPI.MIN)


def min_jacobian(u, degree: int) -> float:
    """Minimum of det(I + Grad u) over all quadrature points of the mesh (global)."""
    mesh = u.function_space.mesh
    pts = compat.quadrature_points(compat.cell_name(mesh), degree)
    return point_minimum(fem.Expression(ufl.det(ufl.Identity(3) + ufl.grad(u)), pts), mesh)


class ConvergenceFailure(RuntimeError):
    """The time stepper could not continue; the message names time, step and reason."""

    def __init__(self, t: float, step: int, dt: float, reason: str, cutbacks: int | None = None,
                 limit: str = ""):
        self.t, self.step, self.dt, self.reason = t, step, dt, reason
        self.cutbacks, self.limit = cutbacks, limit
        after = "the allowed cutbacks" if cutbacks is None else \
            f"{cutbacks} cutback{'s' if cutbacks != 1 else ''}"
        why = f" ({limit})" if limit else ""
        super().__init__(f"step {step} from t = {t:.6g} s with dt = {dt:.3g} s failed "
                         f"after {after}{why}: {reason}")


@dataclass
class StepRecord:
    """What one accepted step did (times in s, wall-clock seconds for the timings)."""
    step: int
    t: float
    dt: float
    newton: int
    linear: int
    cutbacks: int
    wall: float
    assemble: float
    solve: float
    min_J: float | None
    error: float | None = None  # weighted local error estimate (<= 1: within tolerance)
    setup: float = 0.0  # of it in preconditioner set-ups (factorisations, multigrid)
    order: int = 1  # of the step's formula
    rejected: int = 0  # attempts rejected by the error estimate
    # the estimated local error of the step, a local array of the state (None: no estimate)
    local_error: object = field(default=None, repr=False, compare=False)


class TimeStepper:
    """Backward Euler steps of at most ``dt_max`` that land on every breakpoint.

    Parameters
    ----------
    problem
        Has ``set_time(t, dt)``, ``predict(dt, dt_prev)``, ``restore()``, ``commit()``
        and ``displacement()`` (see :class:`skin_fenicsx.model.problem.SkinProblem`); under
        error control also ``history()``, ``state_blocks()``, ``saved_history()``,
        ``rewind()`` and ``commit(accepted=False)`` (the midpoint of a split step).
    newton
        Has ``solve() -> NewtonResult``.
    tspec
        The ``time`` section of the config.
    breakpoints
        Times every run lands on exactly (load changes, snapshots).
    check_J
        Reject a step whose converged state has det F <= 0 at a quadrature point.
    quadrature_degree
        Of the points where J is checked.
    restarts
        Times where the boundary data jump: the history is dropped there, so the next step
        is a backward Euler step (checked by step doubling under error control, and no
        longer than ``dt_initial``).
    """

    def __init__(self, problem, newton, tspec, breakpoints=(), check_J: bool = True,
                 quadrature_degree: int = 2, restarts=()):
        self.problem, self.newton, self.tspec = problem, newton, tspec
        self.breakpoints = sorted(set(float(b) for b in breakpoints if 0 < b < tspec.t_end)
                                  | {float(tspec.t_end)})
        self.check_J = check_J
        self.q = quadrature_degree
        self.restarts = sorted(float(r) for r in restarts if 0 < r < tspec.t_end)
        self.dt_prev: float | None = None
        self.dt_prev2: float | None = None  # the step before dt_prev (BDF2's estimate)
        self.dt_next: float | None = None
        self.total_cutbacks = 0
        self.adaptive = tspec.tol_T is not None or tspec.tol_u is not None
        self._estimator = None
        self.local_error = None  # of the last step with an estimate
        self._half = None  # the first step was taken as two halves of this size
        # states in the history since the start or the last jump of the boundary data,
        # w_n included: BDF2's rate and the error estimate difference only these, never
        # states across a jump (the predictor, an initial guess, extrapolates regardless)
        self.run_len = 0

    # ------------------------------------------------------------------ state
    def state(self) -> dict:
        """The stepper's history (for checkpoints)."""
        return dict(dt_prev=self.dt_prev, dt_prev2=self.dt_prev2, dt_next=self.dt_next,
                    run_len=self.run_len)

    def load_state(self, state: dict) -> None:
        """Restore :meth:`state`."""
        self.dt_prev, self.dt_next = state["dt_prev"], state["dt_next"]
        self.dt_prev2 = state.get("dt_prev2")
        self.run_len = state.get("run_len", 3 if self.dt_prev2 else int(bool(self.dt_prev)))

    def _order_wanted(self) -> int:
        """2 (BDF2) when the scheme is BDF2 and the history since the last jump allows it:
        two states for the formula, three when its error is estimated; else 1."""
        if self.tspec.scheme != "bdf2":
            return 1
        return 2 if self.run_len >= (3 if self.adaptive else 2) else 1

    # ------------------------------------------------------------------- loop
    def _next_stop(self, t):
        for b in self.breakpoints:
            if b > t + 1e-12:
                return b
        return self.tspec.t_end

    def _step_size(self, t, dt):
        """Δt from ``t``: at most ``dt``, landing on the next breakpoint."""
        stop = self._next_stop(t)
        h = min(dt, stop - t)
        if stop - (t + h) < 1e-9 * max(1.0, stop):
            h = stop - t
        return h

    def _attempt(self, t_new, dt, observers):
        p = self.problem
        if self.tspec.scheme == "bdf2":  # a multistep formula needs the step before
            self._order = p.set_time(t_new, dt, self.dt_prev if self._order_wanted() == 2
                                     else None)
        else:
            p.set_time(t_new, dt)
            self._order = 1
        if self.tspec.predictor:
            p.predict(dt, self.dt_prev)  # an initial guess only: extrapolated also across a jump
        else:
            p.restore()
        res = self.newton.solve()
        for obs in observers:
            obs.after_solve(res)
        if not res.converged:
            return res, None, f"Newton did not converge ({res.reason})"
        u = p.displacement() if self.check_J else None
        minJ = min_jacobian(u, self.q) if u is not None else None
        if minJ is not None and not minJ > 0:
            return res, minJ, f"inverted element (min J = {minJ:.3g})"
        return res, minJ, None

    def _estimator_of_problem(self) -> ErrorEstimator:
        if self._estimator is None:
            self._estimator = ErrorEstimator(self.problem.state_blocks(free_only=True), self.tspec,
                                             self.problem.cfg.T_core,
                                             self.problem.mesh.comm)
        return self._estimator

    def _error(self, h: float) -> float | None:
        """The weighted local error of the converged step of size ``h`` (None: no error
        control, or not yet the history the estimate needs)."""
        if not self.adaptive:
            return None
        q, past = self._order, [self.dt_prev, self.dt_prev2][:self._order]
        hist = self.problem.history()
        if self.run_len < q + 1 or any(dh is None for dh in past) or len(hist) < q + 2:
            return None
        est = self._estimator_of_problem()
        errs = est(q, h, past, hist[0].x.array, [f.x.array for f in hist[1:]])
        self.local_error = est.local_error
        return max(errs.values()) if errs else None

    def _doubled_start(self, t, h, res, observers):
        """The first step of an adaptive run, and the first after a jump of the boundary
        data (no history for an estimate), checked by step doubling: the converged step of
        ``h`` is kept aside, and two backward Euler half steps are taken; their difference
        estimates the error of the two half steps (it is (1 − 2^−1) of the full step's
        error for backward Euler, so the estimate is on the safe side).  Accepted: the
        state is that of the half steps, the history holds the midpoint, and :attr:`_half`
        tells :meth:`run` that both past steps were h/2.
        Returns (result, min J, reason or None, error)."""
        p = self.problem
        y_full = p.w.x.array.copy()
        saved = p.saved_history()
        p.restore()
        total = [res]
        r1, _, why = self._attempt(t + h / 2, h / 2, observers)
        total.append(r1)
        minJ = None
        if why is None:
            p.commit(accepted=False)  # the midpoint: one accepted step is the whole h
            r2, minJ, why = self._attempt(t + h, h / 2, observers)
            total.append(r2)
        res = replace(total[-1], **{k: sum(getattr(r, k) for r in total) for k in
                                    ("iterations", "linear_iterations", "assemble_time",
                                     "solve_time", "setup_time")})
        err = None
        if why is None:
            est = self._estimator_of_problem()
            errs = est.weighted(p.w.x.array - y_full, p.w.x.array)
            self.local_error = est.local_error
            err = max(errs.values()) if errs else 0.0
            self._half = h / 2
        if why is not None or err > 1.0:
            p.rewind(saved)
            self._half = None
        return res, minJ, why, err

    def _fail(self, t, h, step, why, cut, rejected):
        ts = self.tspec
        if cut > ts.max_cutbacks:
            limit = f"time.max_cutbacks = {ts.max_cutbacks} reached"
        elif rejected > 50:
            limit = "50 steps in a row over the error tolerance"
        elif rejected:
            limit = f"the error estimate asks for dt below time.dt_min = {ts.dt_min:g} s"
        else:
            limit = f"halving dt again would pass time.dt_min = {ts.dt_min:g} s"
        raise ConvergenceFailure(t, step + 1, h, why, cutbacks=max(cut - 1, 0), limit=limit)

    def _solve_step(self, t, h, step, observers):
        """One accepted step from ``t``: (result, min J, Δt taken, cutbacks, error,
        rejections by the error estimate)."""
        ts = self.tspec
        cut = rejected = 0
        while True:
            self.local_error = None
            res, minJ, why = self._attempt(t + h, h, observers)
            err = self._error(h) if why is None else None
            if why is None and self.adaptive and self.run_len < 2:
                res, minJ, why, err = self._doubled_start(t, h, res, observers)
            if why is None and (err is None or err <= 1.0):
                return res, minJ, h, cut, err, rejected
            self.problem.restore()
            if why is None:  # converged, but over the tolerance
                why = f"local time error {err:.3g} times the tolerance"
                rejected += 1
                h_new = next_step(h, err, self._order, ts.safety, 1.0)
            else:
                cut += 1
                self.total_cutbacks += 1
                h_new = h / 2
            for obs in observers:
                obs.on_reject(t, h, why)
            if cut > ts.max_cutbacks or h_new < ts.dt_min or rejected > 50:
                self._fail(t, h, step, why, cut, rejected if why.startswith("local") else 0)
            h = h_new

    def _grow(self, dt, h, res, cut, err):
        """The step size to try next after a step of ``h`` (``dt`` was asked for)."""
        ts = self.tspec
        if self.adaptive:
            if err is None:  # no estimate yet: keep the step
                return min(h if cut else dt, ts.dt_max)
            return min(next_step(h, err, self._order, ts.safety, ts.growth), ts.dt_max)
        base = dt if cut == 0 else h  # a step trimmed to land on a stop keeps dt
        easy = res.iterations <= ts.easy_newton and cut == 0
        return min(base * ts.growth, ts.dt_max) if easy else base

    def run(self, t0: float, dt0: float, step0: int = 0,
            observers: Sequence = (), should_stop: Callable[[], bool] | None = None) -> float:
        """Advance from ``t0`` to ``t_end`` (or until ``should_stop()`` after a step).

        Parameters
        ----------
        t0, dt0, step0
            Start time, first step size to try, number of steps already taken.
        observers
            Objects with the hooks of :class:`skin_fenicsx.output.observers.Observer`.
        should_stop
            Asked after every accepted step (collectively, on every rank).

        Returns
        -------
        float
            The time reached; ``self.dt_next`` is the step size it would try next.
        """
        ts = self.tspec
        t, dt, step = t0, min(dt0, ts.dt_max), step0
        for obs in observers:
            obs.start(t, step)
        while t < ts.t_end - 1e-12:
            wall0 = _time.perf_counter()
            res, minJ, h, cut, err, rejected = self._solve_step(
                t, self._step_size(t, dt), step, observers)
            self.problem.commit()
            t, step = t + h, step + 1
            self.dt_prev2, self.dt_prev = (self._half, self._half) if self._half else \
                (self.dt_prev, h)
            self.run_len = 2 if self._half else self.run_len + 1
            self._half = None
            dt = self.dt_next = self._grow(dt, h, res, cut, err)
            if any(abs(t - r) < 1e-9 for r in self.restarts):  # boundary data jump here
                self.run_len = 0
                if self.adaptive:
                    dt = self.dt_next = min(dt, ts.dt_initial)
            rec = StepRecord(step=step, t=t, dt=h, newton=res.iterations,
                             linear=res.linear_iterations, cutbacks=cut,
                             wall=_time.perf_counter() - wall0, assemble=res.assemble_time,
                             solve=res.solve_time, setup=res.setup_time, min_J=minJ,
                             error=err,
                             order=self._order, rejected=rejected,
                             local_error=self.local_error)
            for obs in observers:
                obs.on_step(rec)
            if should_stop is not None and should_stop():
                break
        return t
