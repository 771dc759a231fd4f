"""Material laws: one module per law, registered here by name.

A law is a :class:`~.base.MaterialLaw`: its free energy in three parts (shear Ψ_μ(F),
volumetric Ψ_λ(J, ϑ), thermal Ψ_ϑ(ϑ)) and its heat parts (capacity, conductivity J k,
scalar or tensor), in UFL.  ``layers[i].material`` names it (default ``neo_hookean``).
The stress, the tangent, the entropy, the thermoelastic heating, the F-bar and the mixed
variants and the heat flux are derived from these by
:mod:`skin_fenicsx.model.constitutive` for every law; the scene builds one
piecewise-constant field per name in ``parameters`` and integrates each law over its own
layers' cells.

A new law is one module and one :func:`register_law` call (below, or from the code that
uses it, as tests/materials_svk.py does):

* subclass :class:`~.base.MaterialLaw`; set ``name`` and ``parameters``;
* write ``shear_energy``, ``volumetric_energy`` (and ``conductivity``,
  ``thermal_volume_change`` where the defaults, isotropic k0 and no expansion, do not fit);
* for keys of its own on a layer (``layers[i].fibres: {...}``) list them in ``layer_keys``
  and read and check them in ``layer_values`` (``layer.material_keys``; errors by
  :meth:`~.base.MaterialLaw.fail` name the key), with ``example_values`` for the checks;
* give ``closed_form_piola``: tests/test_materials.py checks the derived stress against it,
  and runs the manufactured-solution rates and the Taylor test, for every registered law.
"""

from .base import MaterialLaw, Parameters
from .material import LawPart, Material, piecewise
from .neo_hookean import NeoHookean
from .registry import DEFAULT_MATERIAL, get_law, law_names, layer_laws, register_law

__all__ = ["MaterialLaw", "Parameters", "LawPart", "Material", "piecewise", "NeoHookean",
           "register_law", "get_law", "law_names", "layer_laws", "DEFAULT_MATERIAL"]

register_law(NeoHookean())
