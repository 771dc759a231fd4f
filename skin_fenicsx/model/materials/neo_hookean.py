"""The compressible neo-Hookean law with thermal expansion (eq. 7 of the paper).

Ψ = ½λ ln²J + ½μ(F:F − 3 − 2 ln J) − 3ακ(ϑ − ϑ0) ln J / J
    + c_F[ϑ − ϑ0 − ϑ ln(ϑ/ϑ0)],   κ = λ + 2μ/3,

with (λ, μ) from the layer's E and ν, isotropic Duhamel conduction k0 and the thermal
expansion α of the layer.
"""

from __future__ import annotations

import ufl

from ..constitutive import thermal_volume_change
from .base import MaterialLaw

__all__ = ["NeoHookean", "lame_parameters", "bulk_modulus"]


def lame_parameters(E, nu):
    """(λ, μ) in N/mm² from Young's modulus E and Poisson's ratio ν."""
    lmbda = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    return lmbda, mu


def bulk_modulus(lmbda, mu):
    """κ = λ + 2μ/3."""
    return lmbda + 2 * mu / 3


class NeoHookean(MaterialLaw):
    """Eq. 7: the law of every layer unless ``layers[i].material`` names another."""

    name = "neo_hookean"
    parameters = ("E", "nu", "rho", "c", "k0", "alpha")

    def shear_energy(self, F, p):
        """½μ(F:F − 3 − 2 ln J): no term grows as ν → ½, and it grows without bound as
        J → 0 by itself (the split leaves each part bounded below)."""
        _, mu = lame_parameters(p.E, p.nu)
        J = ufl.det(F)
        d = F.ufl_shape[0]
        return 0.5 * mu * (ufl.inner(F, F) - d - 2 * ufl.ln(J))

    def volumetric_energy(self, J, theta, p):
        """½λ ln²J − 3ακ(ϑ − ϑ0) ln J / J."""
        lmbda, mu = lame_parameters(p.E, p.nu)
        kappa = bulk_modulus(lmbda, mu)
        lnJ = ufl.ln(J)
        return 0.5 * lmbda * lnJ**2 - 3 * p.alpha * kappa * (theta - p.theta0) * lnJ / J

    def thermal_volume_change(self, theta, p):
        """exp(3α(ϑ − ϑ0)): Ψ's stress-free J at ϑ to first order (its ln J is
        3α(ϑ − ϑ0) + O((α(ϑ − ϑ0))²))."""
        return thermal_volume_change(theta, p.alpha, p.theta0)

    def closed_form_piola(self, F, theta, p):
        """Eq. 8: P = (λ ln J − μ) F⁻ᵀ + μF − 3ακ/J (ϑ − ϑ0)(1 − ln J) F⁻ᵀ."""
        lmbda, mu = lame_parameters(p.E, p.nu)
        J = ufl.det(F)
        Finv_T = ufl.inv(F).T
        kappa = bulk_modulus(lmbda, mu)
        return ((lmbda * ufl.ln(J) - mu) * Finv_T + mu * F
                - 3 * p.alpha * kappa / J * (theta - p.theta0) * (1 - ufl.ln(J)) * Finv_T)
