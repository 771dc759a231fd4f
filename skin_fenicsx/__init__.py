"""skin_fenicsx: coupled finite-deformation thermo-hyperelasticity of layered skin.

The model is that of McBride, Bargmann, Pond & Limbert (J. Thermal Biology, 2016), as
fixed by the project's model specification.  Modules, bottom to top:
config, constitutive, weakform, compat (no project imports) -> geometry, problem,
solver, output, plots -> scene -> cli.
"""

__version__ = "0.1.0"
