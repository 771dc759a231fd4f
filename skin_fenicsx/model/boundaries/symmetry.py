"""The quarter block's sides: u_x = 0 on the symmetry plane x = 0, u_y = 0 on y = 0, and
with ``boundary.lateral: confined`` u_x = u_y = 0 on the far faces x = L and y = W.
Thermally all four sides are insulated (no data, no term)."""

from __future__ import annotations

from petsc4py import PETSc

from .base import Boundary, BoundaryContext

__all__ = ["Sides"]

_LATERAL = ("confined", "free")


class Sides(Boundary):
    """Symmetry planes and the (confined or free) lateral faces."""

    name = "sides"

    def __init__(self, lateral: str):
        super().__init__()
        if lateral not in _LATERAL:
            raise ValueError(f"boundary.lateral = {lateral!r} is not one of {list(_LATERAL)}")
        self.fixed = [("symmetry_x", (0,)), ("symmetry_y", (1,))]
        if lateral == "confined":
            self.fixed += [("lateral_x", (0, 1)), ("lateral_y", (0, 1))]

    def dirichlet(self, ctx: BoundaryContext) -> list:
        if ctx.u_space is None:
            return []
        zero = PETSc.ScalarType(0.0)
        return [bc for facet, comps in self.fixed for c in comps
                for bc in ctx.dirichlet(zero, ctx.u_space, c, (facet,))]
