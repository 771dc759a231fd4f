"""The interface of a material law: its free energy and heat parts, in pure UFL.

A law gives the Helmholtz free energy per reference volume in three parts,

    Ψ(F, ϑ) = Ψ_μ(F) + Ψ_λ(J, ϑ) + Ψ_ϑ(ϑ),   J = det F,

(:meth:`MaterialLaw.shear_energy`, :meth:`MaterialLaw.volumetric_energy`,
:meth:`MaterialLaw.thermal_energy`), with Ψ_λ the only part whose stiffness grows without
bound as the material becomes incompressible and the part through which temperature and
deformation are coupled; and its heat parts, the capacity c_F and the conductivity.
Everything derived from these (the stress P = ∂Ψ/∂F, the entropy, the thermoelastic
heating, the F-bar and the three-field energies, the heat flux) is written once, for any
law, in :mod:`skin_fenicsx.model.constitutive`.

Parameters reach a law as :class:`Parameters`: name -> UFL value (a piecewise-constant
field of the scene, or a constant), read as attributes (``p.E``), with the reference
temperature ``p.theta0``.  Units: mm, s, N, K.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import ufl

from ...config import ConfigError

__all__ = ["MaterialLaw", "Parameters"]


class Parameters(Mapping):
    """Name -> UFL value of a law's parameters, also read as attributes."""

    def __init__(self, values: Mapping[str, Any]):
        self._values = dict(values)

    def __getitem__(self, name):
        return self._values[name]

    def __iter__(self):
        return iter(self._values)

    def __len__(self):
        return len(self._values)

    def __getattr__(self, name):
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(f"no material parameter {name!r}") from None


class MaterialLaw:
    """A thermo-hyperelastic material law (subclass it; one module per law).

    Class attributes: ``name`` (the value of ``layers[i].material``), ``parameters`` (the
    per-layer numbers the law reads; the scene makes one piecewise-constant field of
    each) and ``layer_keys`` (the keys of a layer's config the law reads beyond the
    fields of :class:`skin_fenicsx.config.Layer`, given as raw YAML values).
    """

    name: ClassVar[str] = ""
    parameters: ClassVar[tuple[str, ...]] = ()
    layer_keys: ClassVar[tuple[str, ...]] = ()

    # ------------------------------------------------------------- per layer
    def layer_values(self, layer, key: str) -> dict[str, float]:
        """The law's parameters of one layer, {name: value}.

        ``layer`` is a :class:`skin_fenicsx.config.Layer`, ``key`` its path in the config
        (``layers[1]``) for error messages.  This default reads each parameter from the
        layer field of that name; a law with ``layer_keys`` reads (and checks) them from
        ``layer.material_keys`` and raises :class:`ConfigError` naming the key.
        """
        return {n: float(getattr(layer, n)) for n in self.parameters}

    def example_values(self) -> dict[str, float]:
        """Values of the parameters that are not fields of a layer, for the manufactured
        solutions and the checks (the law's own scale: every term a fair part)."""
        return {}

    @staticmethod
    def fail(key: str, value: Any, why: str):
        """Raise the :class:`ConfigError` of a bad law-specific value at ``key``."""
        raise ConfigError(f"{key} = {value!r}: {why}")

    # ---------------------------------------------------------------- energy
    def shear_energy(self, F, p: Parameters):
        """Ψ_μ(F), N/mm²: the part of the mechanical energy that stays bounded as the
        material becomes incompressible."""
        raise NotImplementedError

    def volumetric_energy(self, J, theta, p: Parameters):
        """Ψ_λ(J, ϑ), N/mm²: ``J`` is det F, or the dilatation field of the mixed option."""
        raise NotImplementedError

    def thermal_energy(self, theta, p: Parameters):
        """Ψ_ϑ(ϑ) = c_F[ϑ − ϑ0 − ϑ ln(ϑ/ϑ0)], N/mm² (constant capacity c_F)."""
        return self.capacity(p) * (theta - p.theta0 - theta * ufl.ln(theta / p.theta0))

    # ------------------------------------------------------------------ heat
    def capacity(self, p: Parameters):
        """c_F = ρ c, heat capacity per reference volume, N/(mm² K)."""
        return p.rho * p.c

    def conductivity(self, F, p: Parameters):
        """J k: the spatial conductivity per reference volume, N/(s K).

        A scalar k0 (isotropic: the referential flux is Duhamel's Q = −k0 C⁻¹ Grad ϑ of
        eq. 9) or a 3×3 tensor in F (Q = −F⁻¹ (J k) F⁻ᵀ Grad ϑ; for example
        k0 I + k_f (F a0)⊗(F a0) for a fibre a0 convected with the body).  Without the
        pull-back (``physics.duhamel_pullback: false``) it is taken at F = I.
        """
        return p.k0

    def thermal_volume_change(self, theta, p: Parameters):
        """J_ϑ: the stress-free volume change at ϑ (F-bar averages J/J_ϑ); 1 for a law
        without thermal expansion."""
        return 1.0

    def closed_form_piola(self, F, theta, p: Parameters):
        """P(F, ϑ) typed by hand, to check the derived stress; None if the law has none."""
        return None
