"""Residual of the coupled problem (eqs. 10-11) from the constitutive laws, in pure UFL.

Backward Euler in time.  The same function serves the scenes and the manufactured-
solution tests, which add a body force and an extra heat supply.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import ufl

from . import constitutive as cm
from .config import Physics

__all__ = ["Material", "Switches", "coupled_residual"]


@dataclass(frozen=True)
class Material:
    """Material fields as UFL expressions (piecewise-constant functions or constants)."""
    E: Any
    nu: Any
    rho: Any
    c: Any
    k0: Any
    omega_b: Any
    q_met: Any
    alpha: Any
    rho_b: Any
    c_b: Any
    theta_art: Any
    theta0: Any  # reference temperature ϑ0 = ϑ_core, K

    @property
    def c_F(self):
        return self.rho * self.c


#: The physics switches of a scene are the residual's switches (one record, in config).
Switches = Physics


def coupled_residual(*, u, theta, u_n, theta_n, v, s, mat: Material, dt, dx, ds_cool,
                     h, theta_ext, sw: Switches, body_force=None, extra_supply=None,
                     flux_data=None, ds_flux=None):
    """The residual form R_u + R_ϑ.

    ``u``/``theta`` are the unknowns (``u`` may be a zero vector when mechanics is off,
    ``theta`` a constant ϑ0 when temperature is off), ``v``/``s`` their test functions
    (None for a field that is not solved).  ``extra_supply`` is a heat supply per
    reference volume; ``flux_data`` an outward referential flux on ``ds_flux`` (both
    used by manufactured solutions).  Returns (form, dict of diagnostics expressions).
    """
    F, J, C = cm.kinematics(u)
    th = ufl.variable(theta)
    lmbda, mu = cm.lame_parameters(mat.E, mat.nu)
    P = cm.piola_stress(F, th, lmbda, mu, mat.alpha, mat.c_F, mat.theta0)
    form = 0
    if v is not None:
        form += ufl.inner(P, ufl.grad(v)) * dx
        if body_force is not None:
            form -= ufl.inner(body_force, v) * dx
    if s is not None:
        Q = cm.duhamel_flux(ufl.grad(th), C, mat.k0, pullback=sw.duhamel_pullback)
        supplies = []
        if sw.perfusion:
            supplies.append(cm.pennes_supply(th, mat.rho_b, mat.c_b, mat.omega_b,
                                             mat.theta_art))
        if sw.metabolism:
            supplies.append(cm.metabolic_supply(mat.q_met))
        form += mat.c_F * (th - theta_n) / dt * s * dx - ufl.inner(Q, ufl.grad(s)) * dx
        if supplies:
            form -= cm.reference_supply(J, sum(supplies)) * s * dx
        if extra_supply is not None:
            form -= extra_supply * s * dx
        if sw.thermoelastic_heating and sw.mechanics:
            F_n = ufl.Identity(len(u)) + ufl.grad(u_n)
            H_e = cm.thermoelastic_heating(P, th, (F - F_n) / dt)
            form += H_e * s * dx
        if ds_cool is not None:
            N = ufl.FacetNormal(ds_cool.ufl_domain())
            ratio = cm.area_ratio(J, C, N, sw.area_ratio if sw.mechanics else "none")
            form += cm.newton_cooling_flux(th, h, theta_ext, ratio) * s * ds_cool
        if flux_data is not None:
            form += flux_data * s * ds_flux
    diagnostics = dict(F=F, J=J, C=C, P=P,
                       sigma=cm.cauchy_stress(P, F), E=cm.green_lagrange(F))
    return form, diagnostics
