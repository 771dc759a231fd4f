"""Material laws: one module per law, registered here by name.

A law is a :class:`~.base.MaterialLaw` (its free energy parts and heat parts in UFL);
``layers[i].material`` names it (default ``neo_hookean``).  A new law is one module and
one :func:`register_law` call below (or from the code that uses it, as the tests do).
"""

from .base import MaterialLaw, Parameters
from .material import LawPart, Material, piecewise
from .neo_hookean import NeoHookean
from .registry import DEFAULT_MATERIAL, get_law, law_names, layer_laws, register_law

__all__ = ["MaterialLaw", "Parameters", "LawPart", "Material", "piecewise", "NeoHookean",
           "register_law", "get_law", "law_names", "layer_laws", "DEFAULT_MATERIAL"]

register_law(NeoHookean())
