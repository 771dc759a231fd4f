"""The boundary conditions of a scene, one module each (see :mod:`.base` for the seam).

* :mod:`.contact`: the rigid indenter's temperature and depth on ``boundary.top``;
* :mod:`.cooling`: Newton cooling of the free top face;
* :mod:`.bottom`: the core temperature and the support of the bottom face;
* :mod:`.symmetry`: the symmetry planes and the lateral confinement.

A new boundary is a subclass of :class:`Boundary` in a module of its own, passed to
:class:`~skin_fenicsx.model.problem.SkinProblem` (``boundaries=``) or added here.
"""

from __future__ import annotations

from ...config import Config
from .base import Boundary, BoundaryContext
from .bottom import Bottom
from .contact import ContactPatch, indenter_depth, patch_temperature
from .cooling import NewtonCooling
from .symmetry import Sides

__all__ = ["Boundary", "BoundaryContext", "Bottom", "ContactPatch", "NewtonCooling", "Sides",
           "boundaries_from_config", "indenter_depth", "patch_temperature"]


def boundaries_from_config(cfg: Config, mesh) -> list:
    """The boundaries of a config's scene: the bottom, the sides, the indenter's contact
    and (with ``boundary.cooling`` and the heat equation solved) Newton cooling."""
    b = cfg.boundary
    out = [Bottom(b.bottom, b.bottom_temperature, cfg.T_core, mesh), Sides(b.lateral),
           ContactPatch(cfg.indenter, b.top, mesh)]
    if b.cooling and cfg.physics.temperature:
        out.append(NewtonCooling(cfg, mesh))
    return out
