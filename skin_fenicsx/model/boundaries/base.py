"""The seam every boundary condition of a scene plugs into.

A boundary is one object.  :class:`~skin_fenicsx.model.problem.SkinProblem` composes a
list of them (:func:`skin_fenicsx.model.boundaries.boundaries_from_config`, or a list a
caller passes) and asks each, once, for

* its Dirichlet conditions (:meth:`Boundary.dirichlet`), built once; the problem holds
  them all in ``problem.bcs``, the list the solvers keep a reference to;
* its term of the residual (:meth:`Boundary.residual`): a UFL form added to the
  residual of the momentum and heat balances (Newton cooling, a prescribed flux), or
  None;

and at every step

* :meth:`Boundary.set_time` updates its constants, and :meth:`Boundary.in_force` names
  which of its Dirichlet conditions act at that time (the problem edits ``problem.bcs``
  in place: a lifted contact leaves it);

and for the sensitivities (:mod:`skin_fenicsx.solve.sensitivity`)

* :meth:`Boundary.data_derivative`: the Dirichlet conditions whose data depend on a
  config parameter, with ∂g/∂p;
* :meth:`Boundary.constants`: the constants of its residual term by config name.

Hooks for boundaries that are more than data on the block's facets (a conducting
indenter body): :meth:`Boundary.fields` declares unknowns of its own and
:meth:`Boundary.regions` cells of its own; the problem accepts today only boundaries
that declare neither, and says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from dolfinx import fem

from ...config import Config
from ..geometry import FACETS, Geometry

__all__ = ["Boundary", "BoundaryContext"]


@dataclass(frozen=True)
class BoundaryContext:
    """What a boundary may build on: the block, the spaces, the state's UFL parts.

    ``u_space``/``T_space`` are the (sub)spaces of u and ϑ in the state space (None for a
    field that is not solved); ``u``, ``theta`` the state's displacement and temperature
    (a zero vector / the constant ϑ0 when not solved), ``v``, ``s`` their test functions
    (None when not solved); ``dx``, ``ds`` the cell and facet measures of the problem's
    quadrature degree; ``layer_tags``: layer name -> cell tag, top layer first;
    ``boundaries``: every boundary of the problem (for one that acts where the others
    do not, as Newton cooling does).
    """
    cfg: Config
    geometry: Geometry
    u_space: Any
    T_space: Any
    u: Any
    theta: Any
    v: Any
    s: Any
    dx: Any
    ds: Any
    layer_tags: dict
    boundaries: tuple = ()

    @property
    def mesh(self):
        return self.geometry.mesh

    def measure(self, names):
        """The facet measure of the named FACETS (one name: its tag; more: a tuple)."""
        names = tuple(names)
        if len(names) == 1:
            return self.ds(FACETS[names[0]])
        return self.ds(tuple(FACETS[n] for n in names))

    def dofs(self, space, component, facet_name: str):
        """(dofs, sub-space) of ``space`` (its ``component``, None: all of it) on the
        named facets."""
        fdim = self.mesh.topology.dim - 1
        sub = space if component is None else space.sub(component)
        return fem.locate_dofs_topological(sub, fdim, self.geometry.facets(facet_name)), sub

    def dirichlet(self, value, space, component, facet_names) -> list:
        """One DirichletBC of ``value`` per named facet group on ``space``[component]."""
        out = []
        for name in facet_names:
            dofs, sub = self.dofs(space, component, name)
            out.append(fem.dirichletbc(value, dofs, sub))
        return out


class Boundary:
    """One boundary condition of a scene (the base does nothing: override what applies)."""

    #: a short name for messages and lookups
    name = "boundary"

    def __init__(self):
        self.bcs: list = []

    def attach(self, ctx: BoundaryContext):
        """Build the Dirichlet conditions (kept in ``self.bcs``) and return the residual
        term (None: no term).  Called once by the problem."""
        if self.fields() or self.regions():
            raise NotImplementedError(
                f"boundary {self.name!r} declares fields {self.fields()} or regions "
                f"{self.regions()} of its own: SkinProblem does not add them yet")
        self.bcs = list(self.dirichlet(ctx))
        return self.residual(ctx)

    # ------------------------------------------------------------- hooks
    def fields(self) -> tuple:
        """Unknowns of its own (name, element) the state space would need (none)."""
        return ()

    def regions(self) -> tuple:
        """Cell regions of its own the mesh would need (none)."""
        return ()

    def dirichlet(self, ctx: BoundaryContext) -> list:
        """Its Dirichlet conditions (built once)."""
        return []

    def residual(self, ctx: BoundaryContext):
        """Its term of the residual form, or None."""
        return None

    def set_time(self, t: float) -> None:
        """Update its data to time ``t`` (the end of the step being solved)."""

    def in_force(self, t: float) -> list:
        """Its Dirichlet conditions that act at time ``t`` (all, unless overridden)."""
        return self.bcs

    def holds_top(self) -> tuple:
        """The FACETS of the top face where its data act through the whole run (no Newton
        cooling there)."""
        return ()

    # ------------------------------------------------------ sensitivities
    def data_derivative(self, name: str, t: float) -> list:
        """[(DirichletBC, ∂g/∂p)] for the config parameter ``name`` at time ``t``: its
        conditions in force whose data g depend on it (per unit of the parameter)."""
        return []

    def constants(self) -> dict:
        """{config parameter: fem.Constant} of its residual term."""
        return {}

    def force_dofs(self) -> np.ndarray | None:
        """Owned dofs where its reaction is a force of the scene (None: none)."""
        return None
