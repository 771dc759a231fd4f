"""Coefficients of the time schemes and the local error estimate of a step.

Backward Euler (order 1) and variable-step BDF2 (order 2) both write the time derivative
at t_{n+1} as ẏ ≈ a0 (y − y_n) − a2 (y_n − y_{n−1})
(:class:`~skin_fenicsx.model.weakform.BDF2Rate`).

The local error of a step is estimated by Milne's device: the solution y_c of the implicit
step and an explicit prediction y_p, the polynomial through the last p + 1 accepted states
(p the order), differ by (C_c − C_p) h^{p+1} y^{(p+1)} to leading order, where C_c and C_p
are the error constants of the two formulas on the actual step sizes.  So the local error
of y_c is C_c/(C_c − C_p) (y_c − y_p).  Both constants are found by applying the formulas to
the polynomial t^{p+1}, whose (p+1)-th derivative is constant, on the steps taken: the
estimate is exact for it, and holds for any step-size history.
"""

from __future__ import annotations

import math

import numpy as np
from mpi4py import MPI

from ..model.weakform import bdf_coefficients

__all__ = ["extrapolation_weights", "milne_factor", "ErrorEstimator",
           "next_step"]


def extrapolation_weights(times, t: float) -> np.ndarray:
    """Weights of the values at ``times`` in the polynomial through them, evaluated at ``t``."""
    times = np.asarray(times, dtype=float)
    out = np.ones(len(times))
    for i, ti in enumerate(times):
        for j, tj in enumerate(times):
            if j != i:
                out[i] *= (t - tj) / (ti - tj)
    return out


def milne_factor(order: int, h: float, past_steps) -> float:
    """C_c/(C_c − C_p): the local error of the implicit step is this times (y_c − y_p).

    Parameters
    ----------
    order
        1 (backward Euler, linear prediction) or 2 (BDF2, quadratic prediction).
    h
        This step.
    past_steps
        The last ``order`` accepted steps, newest first (h_n, h_{n−1}).

    Returns
    -------
    float
    """
    # times relative to t_n: t_{n+1} = h, t_n = 0, t_{n-1} = -h_n, t_{n-2} = -h_n - h_{n-1}
    past = [0.0]
    for dh in past_steps[:order]:
        past.append(past[-1] - dh)
    p = order + 1

    def y(t):
        return t ** p

    a0, a2, _ = bdf_coefficients(h, past_steps[0] if order == 2 else None)
    dy = p * h ** (p - 1)  # ẏ at t_{n+1}
    y_c = y(0.0) + (dy + (a2 * (y(0.0) - y(past[1])) if order == 2 else 0.0)) / a0
    err_c = y_c - y(h)
    err_p = float(np.dot(extrapolation_weights(past, h), [y(t) for t in past])) - y(h)
    return err_c / (err_c - err_p)


class ErrorEstimator:
    """The weighted local error of a step: max over the nodes of |e_i| / (tol + rel |y_i|),
    per field (ϑ against ``tol_T`` in K, u against ``tol_u`` in mm; |y_i| = |ϑ_i − ϑ_core|
    and |u_i|).  A step is accepted when the result is at most 1.

    Parameters
    ----------
    blocks
        {"u": owned dof indices, "T": owned dof indices} of the state vector.
    tspec
        The ``time`` section: ``tol_T``, ``tol_u``, ``tol_rel``.
    T_core
        The reference of the relative part of ϑ (K).
    comm
        For the global maximum.
    """

    def __init__(self, blocks: dict, tspec, T_core: float, comm):
        self.comm = comm
        tols = {"u": tspec.tol_u, "T": tspec.tol_T}
        self.fields = [(k, idx, tols[k], T_core if k == "T" else 0.0)
                       for k, idx in blocks.items() if tols.get(k) is not None]
        self.rel = tspec.tol_rel
        self.local_error = None  # the estimate of the last call, a local array of the state

    def __call__(self, order: int, h: float, past_steps, y_c: np.ndarray,
                 history: list[np.ndarray]) -> dict[str, float]:
        """{field: weighted error} of the step to ``y_c`` from ``history`` (y_n, y_{n−1},
        ... newest first; ``order`` + 1 of them)."""
        past = [0.0]
        for dh in past_steps[:order]:
            past.append(past[-1] - dh)
        weights = extrapolation_weights(past, h)
        y_p = sum(wk * yk for wk, yk in zip(weights, history[:order + 1]))
        e = milne_factor(order, h, past_steps) * (y_c - y_p)
        return self.weighted(e, y_c)

    def weighted(self, e: np.ndarray, y_c: np.ndarray) -> dict[str, float]:
        """{field: weighted error} of the local error estimate ``e`` of the step to ``y_c``
        (kept as :attr:`local_error`)."""
        self.local_error = e
        out = {}
        for name, idx, tol, ref in self.fields:
            scale = tol + self.rel * np.abs(y_c[idx] - ref)
            local = float(np.max(np.abs(e[idx]) / scale)) if idx.size else 0.0
            out[name] = self.comm.allreduce(local, op=MPI.MAX)
        return out


def next_step(h: float, err: float, order: int, safety: float, grow_max: float,
              shrink_min: float = 0.2) -> float:
    """The step size that would give a weighted error of ``safety`` (err ∝ h^{p+1}),
    limited to [shrink_min, grow_max] times ``h``."""
    if err <= 0.0 or not math.isfinite(err):
        return h * (grow_max if err == 0.0 else shrink_min)
    factor = safety * err ** (-1.0 / (order + 1))
    return h * min(grow_max, max(shrink_min, factor))
