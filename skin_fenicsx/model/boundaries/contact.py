"""The rigid indenter's contact: ϑ = the patch temperature and u_z = −depth(t) on the
facets ``boundary.top`` chooses (the patch, the whole top face, or none).

``indenter.release: lift`` ends the contact at ``t_press``: the ϑ data leave the
problem's conditions and the patch cools like the rest of the top face.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from dolfinx import fem
from petsc4py import PETSc

from ...config import Indenter
from .base import Boundary, BoundaryContext

__all__ = ["ContactPatch", "indenter_depth", "patch_temperature", "TOP_FACETS"]

#: The facets of the indenter's data by ``boundary.top``.
TOP_FACETS = {"patch": ("patch",), "whole": ("patch", "top_free"), "none": ()}

_EPS = 1e-12  # t_press counts as stage I


def indenter_depth(ind: Indenter, t: float) -> float:
    """Downward displacement of the patch at time t (mm, positive into the skin)."""
    if t <= ind.t_press:
        return ind.depth * t / ind.t_press
    if t <= ind.t_release:
        return ind.depth * (ind.t_release - t) / (ind.t_release - ind.t_press)
    return 0.0


def patch_temperature(ind: Indenter, t: float) -> float:
    """Patch temperature (K): T_press in stage I (t <= t_press), T_release after."""
    return ind.T_press if t <= ind.t_press + _EPS else ind.T_release


class ContactPatch(Boundary):
    """The indenter's temperature and depth ramp on its facets."""

    name = "contact"

    def __init__(self, indenter: Indenter, top: str, mesh):
        super().__init__()
        if top not in TOP_FACETS:
            raise ValueError(f"boundary.top = {top!r} is not one of {sorted(TOP_FACETS)}")
        self.indenter, self.facet_names = indenter, TOP_FACETS[top]
        scalar = lambda v: fem.Constant(mesh, PETSc.ScalarType(v))  # noqa: E731
        self.T_patch = scalar(patch_temperature(indenter, 0.0))
        self.depth = scalar(0.0)  # mm, positive into the skin
        self.u_z = scalar(0.0)  # = −depth
        self.T_bcs: list = []
        self.uz_bcs: list = []
        self._t = 0.0

    def dirichlet(self, ctx: BoundaryContext) -> list:
        if ctx.u_space is not None:
            self.uz_bcs = ctx.dirichlet(self.u_z, ctx.u_space, 2, self.facet_names)
        if ctx.T_space is not None:
            self.T_bcs = ctx.dirichlet(self.T_patch, ctx.T_space, None, self.facet_names)
        return self.uz_bcs + self.T_bcs

    def lifted(self, t: float) -> bool:
        """Whether the contact has ended at time t (``release: lift`` after t_press)."""
        return self.indenter.release == "lift" and t > self.indenter.t_press + _EPS

    def set_time(self, t: float) -> None:
        self._t = t
        d = indenter_depth(self.indenter, t)
        self.depth.value = d
        self.u_z.value = -d
        self.T_patch.value = patch_temperature(self.indenter, t)

    def in_force(self, t: float) -> list:
        if self.lifted(t):
            return [bc for bc in self.bcs if all(bc is not c for c in self.T_bcs)]
        return self.bcs

    def holds_top(self) -> tuple:
        """Its facets, unless it lifts (then the patch cools once the contact ends; in
        stage I cooling on its data rows has no effect)."""
        return () if self.indenter.release == "lift" else self.facet_names

    def data_derivative(self, name: str, t: float) -> list:
        """indenter.T_press: ∂ϑ/∂T_press = 1 in stage I, 0 after; indenter.depth:
        ∂u_z/∂depth = −depth(t)/depth, the ramp's shape."""
        ind = self.indenter
        if name == "indenter.T_press":
            bcs = [] if self.lifted(t) else self.T_bcs
            return [(bc, 1.0 if t <= ind.t_press + _EPS else 0.0) for bc in bcs]
        if name == "indenter.depth":
            shape = -indenter_depth(replace(ind, depth=1.0), t)
            return [(bc, shape) for bc in self.uz_bcs]
        return []

    def force_dofs(self) -> np.ndarray | None:
        """The owned u_z dofs of its facets (the punch's reaction), None without them."""
        if not self.uz_bcs:
            return None
        owned = []
        for bc in self.uz_bcs:
            idx, n_owned = bc.dof_indices()
            owned.append(idx[:n_owned])
        return np.unique(np.concatenate(owned))
