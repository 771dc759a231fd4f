"""Newton cooling of the top face where no other boundary holds data for the whole run.

The outward referential flux h a (ϑ − ϑ_ext) on the free top face (with the area
ratio a of ``physics.area_ratio`` when mechanics is solved, by the vertex rule where the
heat equation of the top layer takes it: :func:`~skin_fenicsx.model.weakform.cooling_term`).
With the contact's data on the patch for the whole run (``release: hold``) the patch is
not cooled; a lifting contact lets the patch cool once it is free (on the data rows of
stage I the term has no effect).
"""

from __future__ import annotations

from dolfinx import fem
from petsc4py import PETSc

from ...config import Config
from ..weakform import cooling_term
from .base import Boundary, BoundaryContext

__all__ = ["NewtonCooling", "TOP"]

#: The facets of the top face.
TOP = ("patch", "top_free")


class NewtonCooling(Boundary):
    """h (ϑ − ϑ_ext) out through the free top face (``surface.h``, ``surface.T_ext``)."""

    name = "cooling"

    def __init__(self, cfg: Config, mesh):
        super().__init__()
        self.cfg = cfg
        self.h = fem.Constant(mesh, PETSc.ScalarType(cfg.surface.h))
        self.T_ext = fem.Constant(mesh, PETSc.ScalarType(cfg.surface.T_ext))
        self.facet_names: tuple = ()

    def cooled_facets(self, boundaries) -> tuple:
        """The top facets no boundary of ``boundaries`` holds for the whole run."""
        held = {name for b in boundaries for name in b.holds_top()}
        return tuple(name for name in TOP if name not in held)

    def measure(self, ctx: BoundaryContext):
        """The cooled facets' measure (None: none is cooled)."""
        self.facet_names = self.cooled_facets(ctx.boundaries)
        return ctx.measure(self.facet_names) if self.facet_names else None

    def residual(self, ctx: BoundaryContext):
        ds = self.measure(ctx)
        if ds is None or ctx.s is None:
            return None
        return cooling_term(ctx.theta, ctx.u, ctx.s, ctx.cfg.physics, ds, self.h, self.T_ext,
                            ctx.layer_tags)

    def constants(self) -> dict:
        return {"surface.h": self.h, "surface.T_ext": self.T_ext}
