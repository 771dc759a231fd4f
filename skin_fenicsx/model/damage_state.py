"""The damage integral Ω as part of the model's state.

Ω lives at the ϑ nodes (the collapsed ϑ space) and is what the residual reads under
``physics.damage_perfusion``.  It is advanced by the problem when a step is accepted
(:meth:`skin_fenicsx.model.problem.SkinProblem.commit`), never by an observer, so no
order of the observers can change it: each accepted step adds
:func:`skin_fenicsx.model.damage.step_integral` of its layer's model, ϑ linear from the
last accepted state to the new one over the accepted step.  A step the stepper takes as
two halves (the step-doubling start of error control) is one accepted step: its midpoint
only shifts the history, and Ω advances over the whole step once it is accepted.  A
failed or rejected attempt never touches Ω.  Checkpoints store Ω with the rest of the
state (:meth:`DamageState.fields`).
"""

from __future__ import annotations

import time as _time

import numpy as np
from dolfinx import fem

from .. import compat
from .damage import step_integral

__all__ = ["DamageState", "node_groups"]


def node_groups(V, cell_tags, models) -> list[tuple[object, np.ndarray]]:
    """(model, local dofs of V) per distinct damage model; ``models`` are the layers' own,
    top first (cell tag i + 1 for layer i); a dof on an interface takes the model of the
    layer above (layers are assigned bottom first)."""
    cells_dofs = compat.adjacency_array(V.dofmap.list)
    n_local = (V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts) * \
        V.dofmap.index_map_bs
    owner = np.full(n_local, -1, dtype=np.int64)
    for i in range(len(models), 0, -1):
        owner[cells_dofs[cell_tags.find(i)].ravel()] = i - 1
    groups: dict = {}
    for i, m in enumerate(models):
        key = next((k for k in groups if k == m), m)
        groups.setdefault(key, []).append(i)
    return [(m, np.flatnonzero(np.isin(owner, idx))) for m, idx in groups.items()]


class DamageState:
    """Ω at the last accepted state, and its advance over each accepted step.

    Parameters
    ----------
    V
        The ϑ space (collapsed) that holds Ω.
    cell_tags
        The layers' cell tags (layer i has tag i + 1, top first).
    models
        The damage model of each layer, top first.
    """

    def __init__(self, V, cell_tags, models):
        self.omega = fem.Function(V, name="omega")
        self.groups = node_groups(V, cell_tags, models)
        self._start = None  # (ϑ at the last accepted state, Δt so far) inside a split step
        self.wall = 0.0  # s spent in the step integrals

    def advance(self, theta_n: np.ndarray, theta: np.ndarray, dt: float,
                accepted: bool = True) -> None:
        """The step from ϑ_n (the last committed state) to ϑ over ``dt`` is committed.

        ``accepted``: the step ends an accepted step (Ω advances over all of it, from the
        last accepted state); False: it is the first half of a step taken in two, whose
        start is kept until the whole step is accepted (or :meth:`discard`-ed).
        """
        theta0, span = (theta_n.copy(), 0.0) if self._start is None else self._start
        span += dt
        if not accepted:
            self._start = (theta0, span)
            return
        self._start = None
        wall0 = _time.perf_counter()
        arr = self.omega.x.array
        for model, dofs in self.groups:
            arr[dofs] += step_integral(model, theta0[dofs], theta[dofs], span)
        self.wall += _time.perf_counter() - wall0

    def discard(self) -> None:
        """Forget the first half of a split step that was not accepted."""
        self._start = None

    def fields(self) -> dict:
        """{name: Function} of the state to checkpoint."""
        return {"omega": self.omega}
