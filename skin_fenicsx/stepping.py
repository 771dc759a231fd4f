"""The time loop: backward Euler steps that land on every breakpoint, with cutbacks.

The stepper restores the last good state and halves Δt after a failed Newton solve, a
NaN/Inf residual or an inverted element (J <= 0 at a quadrature point), and stops with
:class:`ConvergenceFailure` naming time, step and reason when it cannot go on.  Outputs,
statistics, checkpoints and monitors are observers (:mod:`skin_fenicsx.observers`),
called at fixed points of every step.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from . import compat

__all__ = ["ConvergenceFailure", "StepRecord", "TimeStepper", "min_jacobian"]


def min_jacobian(u, degree: int) -> float:
    """Minimum of det(I + Grad u) over all quadrature points of the mesh (global)."""
    mesh = u.function_space.mesh
    pts = compat.quadrature_points(compat.cell_name(mesh), degree)
    expr = fem.Expression(ufl.det(ufl.Identity(3) + ufl.grad(u)), pts)
    n = mesh.topology.index_map(mesh.topology.dim).size_local
    vals = compat.expression_eval(expr, mesh, np.arange(n, dtype=np.int32))
    local = float(np.min(vals)) if vals.size else math.inf
    return mesh.comm.allreduce(local, op=MPI.MIN)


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


class TimeStepper:
    """Backward Euler steps of at most ``dt_max`` that land on every breakpoint.

    Parameters
    ----------
    problem
        Has ``set_time(t, dt)``, ``predict(dt, dt_prev)``, ``restore()``, ``commit()``
        and ``displacement()`` (see :class:`skin_fenicsx.problem.SkinProblem`).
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
    """

    def __init__(self, problem, newton, tspec, breakpoints=(), check_J: bool = True,
                 quadrature_degree: int = 2):
        self.problem, self.newton, self.tspec = problem, newton, tspec
        self.breakpoints = sorted(set(float(b) for b in breakpoints if 0 < b < tspec.t_end)
                                  | {float(tspec.t_end)})
        self.check_J = check_J
        self.q = quadrature_degree
        self.dt_prev: float | None = None
        self.dt_next: float | None = None
        self.total_cutbacks = 0

    # ------------------------------------------------------------------ state
    def state(self) -> dict:
        """The stepper's history (for checkpoints)."""
        return dict(dt_prev=self.dt_prev, dt_next=self.dt_next)

    def load_state(self, state: dict) -> None:
        """Restore :meth:`state`."""
        self.dt_prev, self.dt_next = state["dt_prev"], state["dt_next"]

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
        p.set_time(t_new, dt)
        if self.tspec.predictor:
            p.predict(dt, self.dt_prev)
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

    def _solve_step(self, t, h, step, observers):
        """One accepted step from ``t``: (result, min J, Δt taken, cutbacks)."""
        ts = self.tspec
        cut = 0
        while True:
            res, minJ, why = self._attempt(t + h, h, observers)
            if why is None:
                return res, minJ, h, cut
            self.problem.restore()
            for obs in observers:
                obs.on_reject(t, h, why)
            cut += 1
            self.total_cutbacks += 1
            if cut > ts.max_cutbacks or h / 2 < ts.dt_min:
                limit = (f"time.max_cutbacks = {ts.max_cutbacks} reached"
                         if cut > ts.max_cutbacks else
                         f"halving dt again would pass time.dt_min = {ts.dt_min:g} s")
                raise ConvergenceFailure(t, step + 1, h, why, cutbacks=cut - 1, limit=limit)
            h = h / 2

    def _grow(self, dt, h, res, cut):
        """The step size to try next after a step of ``h`` (``dt`` was asked for)."""
        ts = self.tspec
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
            Objects with the hooks of :class:`skin_fenicsx.observers.Observer`.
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
            res, minJ, h, cut = self._solve_step(t, self._step_size(t, dt), step, observers)
            self.problem.commit()
            t, step = t + h, step + 1
            self.dt_prev = h
            dt = self.dt_next = self._grow(dt, h, res, cut)
            rec = StepRecord(step=step, t=t, dt=h, newton=res.iterations,
                             linear=res.linear_iterations, cutbacks=cut,
                             wall=_time.perf_counter() - wall0, assemble=res.assemble_time,
                             solve=res.solve_time, min_J=minJ)
            for obs in observers:
                obs.on_step(rec)
            if should_stop is not None and should_stop():
                break
        return t
