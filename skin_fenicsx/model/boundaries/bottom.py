"""The bottom of the block: the core temperature (``boundary.bottom_temperature: core``;
insulated: no data) and its support (``boundary.bottom``: fixed, u = 0; sliding: u_z = 0).
"""

from __future__ import annotations

from dolfinx import fem
from petsc4py import PETSc

from .base import Boundary, BoundaryContext

__all__ = ["Bottom"]

_SUPPORT = {"fixed": (0, 1, 2), "sliding": (2,)}
_TEMPERATURE = ("core", "insulated")


class Bottom(Boundary):
    """ϑ = ϑ_core (or insulated) and a fixed or sliding support on the bottom face."""

    name = "bottom"

    def __init__(self, support: str, temperature: str, T_core: float, mesh):
        super().__init__()
        if support not in _SUPPORT:
            raise ValueError(f"boundary.bottom = {support!r} is not one of {sorted(_SUPPORT)}")
        if temperature not in _TEMPERATURE:
            raise ValueError(f"boundary.bottom_temperature = {temperature!r} is not one of "
                             f"{list(_TEMPERATURE)}")
        self.components, self.temperature = _SUPPORT[support], temperature
        self.T_bottom = fem.Constant(mesh, PETSc.ScalarType(T_core))
        self.support: dict = {}  # component -> its DirichletBC (built by dirichlet)

    def dirichlet(self, ctx: BoundaryContext) -> list:
        self.support = {}
        out = []
        if ctx.u_space is not None:
            zero = PETSc.ScalarType(0.0)
            for c in self.components:
                self.support[c], = ctx.dirichlet(zero, ctx.u_space, c, ("bottom",))
                out.append(self.support[c])
        if ctx.T_space is not None and self.temperature == "core":
            out += ctx.dirichlet(self.T_bottom, ctx.T_space, None, ("bottom",))
        return out
