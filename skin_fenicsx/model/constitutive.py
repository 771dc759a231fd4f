"""Constitutive laws of the thermo-hyperelastic skin model, in pure UFL.

One function per equation of the model specification (McBride et al. 2016, eqs. 4-9).
Nothing here touches meshes, files, MPI or configuration: inputs are UFL expressions
(or numbers), outputs are UFL expressions.  Units: mm, s, N, K.
"""

from __future__ import annotations

import ufl

__all__ = [
    "lame_parameters", "bulk_modulus", "kinematics", "free_energy", "piola_stress",
    "entropy", "closed_form_piola", "cauchy_stress", "green_lagrange",
    "duhamel_flux", "pennes_supply", "metabolic_supply", "reference_supply",
    "thermoelastic_heating", "area_ratio", "newton_cooling_flux", "fbar", "fbar_stress",
    "thermal_volume_change", "shear_energy", "volumetric_energy", "thermal_energy",
    "mixed_free_energy",
]


def lame_parameters(E, nu):
    """(λ, μ) in N/mm² from Young's modulus E and Poisson's ratio ν."""
    lmbda = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    return lmbda, mu


def bulk_modulus(lmbda, mu):
    """κ = λ + 2μ/3."""
    return lmbda + 2 * mu / 3


def kinematics(u):
    """F = I + Grad u, J = det F, C = FᵀF for a displacement ``u``."""
    d = len(u)
    F = ufl.variable(ufl.Identity(d) + ufl.grad(u))
    return F, ufl.det(F), F.T * F


def shear_energy(F, mu):
    """The μ-scaled part of Ψ (eq. 7), N/mm²: ½μ(F:F − 3 − 2 ln J).

    What remains of the mechanical energy when the λ- and κ-scaled part
    (:func:`volumetric_energy`) is taken out: no term of it grows as ν → ½, and it grows
    without bound as J → 0 by itself (the split leaves each part bounded below).
    """
    J = ufl.det(F)
    d = F.ufl_shape[0]
    return 0.5 * mu * (ufl.inner(F, F) - d - 2 * ufl.ln(J))


def volumetric_energy(J, theta, lmbda, kappa, alpha, theta0):
    """The λ- and κ-scaled part of Ψ (eq. 7), N/mm²: ½λ ln²J − 3ακ(ϑ − ϑ0) ln J / J.

    The only part of the free energy whose stiffness grows without bound as ν → ½, and the
    only part through which temperature and deformation are coupled.  ``J`` may be det F
    or an independent dilatation field (:func:`mixed_free_energy`).
    """
    lnJ = ufl.ln(J)
    return 0.5 * lmbda * lnJ**2 - 3 * alpha * kappa * (theta - theta0) * lnJ / J


def thermal_energy(theta, c_F, theta0, xi0=0.0):
    """The purely thermal part of Ψ (eq. 7): c_F[ϑ − ϑ0 − ϑ ln(ϑ/ϑ0)] − Ξ0(ϑ − ϑ0)."""
    return c_F * (theta - theta0 - theta * ufl.ln(theta / theta0)) - xi0 * (theta - theta0)


def free_energy(F, theta, lmbda, mu, alpha, c_F, theta0, xi0=0.0):
    """Helmholtz free energy Ψ(F, ϑ) per reference volume (eq. 7), N/mm².

    Ψ = ½λ ln²J + ½μ(F:F − 3 − 2 ln J) − 3ακ(ϑ − ϑ0) ln J / J
        + c_F[ϑ − ϑ0 − ϑ ln(ϑ/ϑ0)] − Ξ0(ϑ − ϑ0),

    assembled as :func:`shear_energy` + :func:`volumetric_energy` + :func:`thermal_energy`.
    """
    kappa = bulk_modulus(lmbda, mu)
    return (shear_energy(F, mu)
            + volumetric_energy(ufl.det(F), theta, lmbda, kappa, alpha, theta0)
            + thermal_energy(theta, c_F, theta0, xi0))


def mixed_free_energy(F, Theta, p, theta, lmbda, mu, alpha, c_F, theta0, xi0=0.0):
    """The three-field (Hu–Washizu) energy density Π(F, Θ, p, ϑ), N/mm².

    Π = Ψ_μ(F) + Ψ_λ(Θ, ϑ) + p (J − Θ) + Ψ_ϑ(ϑ), with the dilatation Θ and the pressure p
    independent fields.  Stationarity in p gives Θ = J, and then Π = Ψ(F, ϑ) of eq. 7;
    stationarity in Θ gives p = ∂Ψ_λ/∂Θ.  Discretised with Θ and p one degree below u
    (Taylor–Hood), near-incompressibility is imposed weakly and the P2/Q2 displacement does
    not lock as ν → ½.  ``F``, ``Theta`` and ``p`` should be ``ufl.variable`` s for the
    derivatives.
    """
    kappa = bulk_modulus(lmbda, mu)
    return (shear_energy(F, mu) + volumetric_energy(Theta, theta, lmbda, kappa, alpha, theta0)
            + p * (ufl.det(F) - Theta) + thermal_energy(theta, c_F, theta0, xi0))


def piola_stress(F, theta, lmbda, mu, alpha, c_F, theta0):
    """First Piola-Kirchhoff stress P = ∂Ψ/∂F by symbolic differentiation.

    ``F`` must be a ``ufl.variable`` (as returned by :func:`kinematics`).
    """
    return ufl.diff(free_energy(F, theta, lmbda, mu, alpha, c_F, theta0), F)


def entropy(F, theta, lmbda, mu, alpha, c_F, theta0, xi0=0.0):
    """η = −∂Ψ/∂ϑ per reference volume; ``theta`` must be a ``ufl.variable``."""
    return -ufl.diff(free_energy(F, theta, lmbda, mu, alpha, c_F, theta0, xi0), theta)


def closed_form_piola(F, theta, lmbda, mu, alpha, theta0):
    """Eq. 8 typed by hand; used only to check :func:`piola_stress`."""
    J = ufl.det(F)
    Finv_T = ufl.inv(F).T
    kappa = bulk_modulus(lmbda, mu)
    return ((lmbda * ufl.ln(J) - mu) * Finv_T + mu * F
            - 3 * alpha * kappa / J * (theta - theta0) * (1 - ufl.ln(J)) * Finv_T)


def cauchy_stress(P, F):
    """σ = J⁻¹ P Fᵀ."""
    return P * F.T / ufl.det(F)


def green_lagrange(F):
    """E = ½(C − I)."""
    return 0.5 * (F.T * F - ufl.Identity(F.ufl_shape[0]))


def duhamel_flux(grad_theta, C, k0, pullback=True):
    """Referential heat flux Q = −k0 C⁻¹ Grad ϑ (eq. 9); Fourier −k0 Grad ϑ if not pulled back."""
    if pullback:
        return -k0 * ufl.inv(C) * grad_theta
    return -k0 * grad_theta


def pennes_supply(theta, rho_b, c_b, omega_b, theta_art):
    """Pennes perfusion per current volume, q_per = ρ_b c_b ω_b (ϑ_art − ϑ), N/(mm² s)."""
    return rho_b * c_b * omega_b * (theta_art - theta)


def metabolic_supply(q_met):
    """Metabolic heat per current volume, N/(mm² s) (constant in this model)."""
    return q_met


def reference_supply(J, q):
    """Heat supply per reference volume, Q = J q."""
    return J * q


def thermoelastic_heating(P, theta, F_rate):
    """H_e = −ϑ (∂P/∂ϑ) : Ḟ (eq. 5); ``theta`` must be the variable P depends on."""
    return -theta * ufl.inner(ufl.diff(P, theta), F_rate)


def area_ratio(J, C, N, kind="nanson"):
    """Current-to-reference area ratio of a surface with reference normal N.

    ``"nanson"``: da/dA = J √(N·C⁻¹N) (exact); ``"none"``: 1, as computed in the paper.
    """
    if kind == "none":
        return 1.0
    if kind == "nanson":
        return J * ufl.sqrt(ufl.dot(N, ufl.inv(C) * N))
    raise ValueError(f"area ratio kind {kind!r} is not 'none' or 'nanson'")


def newton_cooling_flux(theta, h, theta_ext, ratio=1.0):
    """Outward referential flux Q·N = h a (ϑ − ϑ_ext) of Newton cooling (eq. 4)."""
    return h * ratio * (theta - theta_ext)


def fbar(F, J_bar):
    """F̄ = (J̄/J)^(1/3) F: the isochoric part of F with the volume change J̄ (det F̄ = J̄).

    With J̄ an average of J over a patch of cells, Ψ(F̄) enforces near-incompressibility
    only in that average, which removes volumetric locking of P1/Q1 displacement.
    """
    return (J_bar / ufl.det(F)) ** (1.0 / 3.0) * F


def fbar_stress(P_bar, F, J_bar):
    """First Piola stress on F of the F-bar method, (J/J̄)^(2/3) P̄ with P̄ = ∂Ψ/∂F̄.

    It is J σ̄ F⁻ᵀ for the Cauchy stress σ̄ = J̄⁻¹ P̄ F̄ᵀ of the modified gradient, i.e.
    ∫ σ̄ : grad δu da on the current configuration pulled back to the reference one.
    Equal to P̄ where J̄ = J (homogeneous deformations).
    """
    return (ufl.det(F) / J_bar) ** (2.0 / 3.0) * P_bar


def thermal_volume_change(theta, alpha, theta0):
    """J_ϑ = exp(3α(ϑ − ϑ0)): the volume change of free thermal expansion to first order.

    (Ψ's stress-free J at ϑ has ln J = 3α(ϑ − ϑ0) + O((α(ϑ − ϑ0))²).)  The F-bar option
    averages J/J_ϑ, the mechanical part of the volume change.
    """
    return ufl.exp(3 * alpha * (theta - theta0))
