"""The thermo-hyperelastic model in pure UFL, for any material law.

One function per equation of the model specification (McBride et al. 2016, eqs. 4-11)
that does not depend on the material law, and the quantities every law's free energy
gives by the same rule: Ψ = Ψ_μ(F) + Ψ_λ(J, ϑ) + Ψ_ϑ(ϑ) and its stress, entropy and
three-field form.  A law (:class:`skin_fenicsx.model.materials.MaterialLaw`) supplies the
three parts of Ψ and its heat parts; ``p`` is its :class:`~skin_fenicsx.model.materials.
Parameters`.  Nothing here touches meshes, files, MPI or configuration: inputs are UFL
expressions (or numbers), outputs are UFL expressions.  Units: mm, s, N, K.
"""

from __future__ import annotations

import ufl

__all__ = [
    "kinematics", "free_energy", "piola_stress", "entropy", "mixed_free_energy", "stresses",
    "heat_flux",
    "cauchy_stress", "green_lagrange", "duhamel_flux", "pennes_supply", "metabolic_supply",
    "reference_supply", "thermoelastic_heating", "area_ratio", "newton_cooling_flux", "fbar",
    "fbar_stress", "thermal_volume_change",
]


def kinematics(u):
    """F = I + Grad u, J = det F, C = FᵀF for a displacement ``u``."""
    d = len(u)
    F = ufl.variable(ufl.Identity(d) + ufl.grad(u))
    return F, ufl.det(F), F.T * F


def free_energy(law, F, theta, p):
    """Helmholtz free energy Ψ(F, ϑ) per reference volume, N/mm²:
    Ψ_μ(F) + Ψ_λ(det F, ϑ) + Ψ_ϑ(ϑ) of ``law`` (eq. 7 for the neo-Hookean law)."""
    return (law.shear_energy(F, p) + law.volumetric_energy(ufl.det(F), theta, p)
            + law.thermal_energy(theta, p))


def mixed_free_energy(law, F, Theta, pressure, theta, p):
    """The three-field (Hu–Washizu) energy density Π(F, Θ, p, ϑ), N/mm².

    Π = Ψ_μ(F) + Ψ_λ(Θ, ϑ) + p (J − Θ) + Ψ_ϑ(ϑ), with the dilatation Θ and the pressure p
    independent fields.  Stationarity in p gives Θ = J, and then Π = Ψ(F, ϑ);
    stationarity in Θ gives p = ∂Ψ_λ/∂Θ.  Discretised with Θ and p one degree below u
    (Taylor–Hood), near-incompressibility is imposed weakly and the P2/Q2 displacement does
    not lock as ν → ½.  ``F``, ``Theta`` and ``pressure`` should be ``ufl.variable`` s for
    the derivatives.
    """
    return (law.shear_energy(F, p) + law.volumetric_energy(Theta, theta, p)
            + pressure * (ufl.det(F) - Theta) + law.thermal_energy(theta, p))


def piola_stress(law, F, theta, p):
    """First Piola-Kirchhoff stress P = ∂Ψ/∂F by symbolic differentiation.

    ``F`` must be a ``ufl.variable`` (as returned by :func:`kinematics`).
    """
    return ufl.diff(free_energy(law, F, theta, p), F)


def entropy(law, F, theta, p):
    """η = −∂Ψ/∂ϑ per reference volume; ``theta`` must be a ``ufl.variable``."""
    return -ufl.diff(free_energy(law, F, theta, p), theta)


def stresses(law, F, theta, p, volumetric="standard", J_hat=None, Theta=None, pressure=None):
    """(F_m, P_m, P): the gradient the energy sees, its stress, and the stress of the
    momentum balance, for any law.

    ``standard``: F, P = ∂Ψ/∂F, P.  ``fbar``: F̄ of the volume change ``J_hat``,
    P̄ = ∂Ψ/∂F̄ and its pull to F (:func:`fbar_stress`).  ``mixed``: Θ (``Theta``), the
    dilatation stress ∂Π/∂Θ and P = ∂Π/∂F of the three-field energy with ``pressure``.
    ``F`` must be a ``ufl.variable``, and ``theta`` too for derivatives in ϑ.
    """
    if volumetric == "fbar":
        F_m = ufl.variable(fbar(F, J_hat))
        P_m = piola_stress(law, F_m, theta, p)
        return F_m, P_m, fbar_stress(P_m, F, J_hat)  # in equilibrium: ∫ P : Grad δu = 0
    if volumetric == "mixed":
        Theta = ufl.variable(Theta)
        Pi = mixed_free_energy(law, F, Theta, pressure, theta, p)
        return Theta, ufl.diff(Pi, Theta), ufl.diff(Pi, F)
    if volumetric == "standard":
        P = piola_stress(law, F, theta, p)
        return F, P, P
    raise ValueError(f"volumetric formulation {volumetric!r} is not 'standard', 'fbar' or "
                     "'mixed'")


def heat_flux(law, F, C, grad_theta, p, pullback=True):
    """Referential heat flux Q of the law's conductivity J k (:meth:`MaterialLaw.
    conductivity`): Duhamel's −k0 C⁻¹ Grad ϑ (eq. 9) for a scalar, −F⁻¹ (J k) F⁻ᵀ Grad ϑ
    for a tensor; without the pull-back, Fourier's −(J k at F = I) Grad ϑ."""
    if not pullback:
        F = ufl.Identity(F.ufl_shape[0])
    K = law.conductivity(F, p)
    if getattr(K, "ufl_shape", ()) == ():
        return duhamel_flux(grad_theta, C, K, pullback)
    if not pullback:
        return -K * grad_theta
    Finv = ufl.inv(F)
    return -Finv * K * Finv.T * grad_theta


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
    """J_ϑ = exp(3α(ϑ − ϑ0)): the volume change of free isotropic thermal expansion with
    the coefficient α, to first order (for eq. 7, Ψ's stress-free J at ϑ has
    ln J = 3α(ϑ − ϑ0) + O((α(ϑ − ϑ0))²)).  The F-bar option averages J/J_ϑ, the
    mechanical part of the volume change (:meth:`MaterialLaw.thermal_volume_change`)."""
    return ufl.exp(3 * alpha * (theta - theta0))
