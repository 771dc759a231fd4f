"""Residual of the coupled problem (eqs. 10-11) from the material laws, in pure UFL.

Backward Euler or variable-step BDF2 in time (``dt`` a constant or a :class:`BDF2Rate`).
The same function serves the scenes and the manufactured-solution tests, which add a body
force and an extra heat supply.  Every term that depends on the material law (stress,
capacity, conduction, thermoelastic heating, the F-bar and mixed volume terms) is built
from the law's free energy and heat parts (:mod:`skin_fenicsx.model.materials`) and
integrated over that law's cells; with one law for the whole scene the measure is the
whole ``dx``.

Options of the discretisation (``physics`` in a config, see docs/stability.md):

* ``volumetric: fbar``: the F-bar method.  The whole free energy, its shear part
  included, is evaluated at F̄ = (Ĵ/J)^(1/3) F with Ĵ = J̄ J_ϑ, where J_ϑ is the law's
  thermal volume change (:meth:`MaterialLaw.thermal_volume_change`, exp(3α(ϑ − ϑ0)) for
  eq. 7) and J̄, an extra field of the state, an average of the mechanical volume change
  J/J_ϑ: on hexahedra the cell mean (DG0, ∫_cell (J̄ − J/J_ϑ) r dV = 0), on tetrahedra,
  whose J is constant per cell already, the volume-weighted nodal average (P1, the same
  equation with the vertex rule on the J̄ term).  It is not the mean-dilatation Q1/P0
  element, which evaluates only the volumetric energy at the mean dilatation and comes
  from a three-field energy (``volumetric: mixed`` is a three-field element too, with
  continuous Θ and p); the F-bar residual is not the gradient of an energy and its
  tangent is not symmetric.  Near-incompressibility is
  enforced once per cell of a hexahedral mesh, or once per node of a tetrahedral one,
  instead of at every quadrature point, which removes the volumetric locking of P1/Q1
  displacement as ν -> 0.5.  Only the mechanical part is averaged: the thermal
  expansion of a cell across which ϑ varies stays pointwise (averaging J itself would
  leave a thermal pressure 3ακ(ϑ − ϑ̄) within the cell that nothing balances when κ is
  large).  Homogeneous states (J/J_ϑ uniform) give F̄ = F: the F-bar solution is then
  exactly the standard one.  The momentum residual is the current-configuration virtual
  work of σ̄ = σ(F̄) pulled back; its tangent, like every tangent here, is
  ``ufl.derivative`` of the residual, so Newton stays exact.  The thermoelastic heating
  is −ϑ ∂²Ψ/∂ϑ∂F̄ : dF̄/dt (derivative at fixed F̄).
* ``volumetric: mixed``: the three-field (Hu–Washizu) energy Π = Ψ_μ(F) + Ψ_λ(Θ, ϑ) +
  p (J − Θ) + Ψ_ϑ(ϑ) of the law (:func:`constitutive.mixed_free_energy`), with the
  dilatation Θ and the pressure p fields of the state, one degree below the P2/Q2 displacement
  (Taylor–Hood).  The residual is the gradient of ∫ Π (momentum, ∫ ∂Π/∂Θ δΘ,
  ∫ (J − Θ) δp), so the tangent is symmetric; the pair is inf-sup stable and does not
  lock as ν -> 0.5.
  The thermal expansion and the thermoelastic heating enter through Ψ_λ(Θ, ϑ) only
  (H_e = −ϑ ∂²Π/∂ϑ∂Θ Θ̇).
* ``heat_quadrature: vertex``: every term of the heat equation but the thermoelastic
  heating (capacity, conduction, perfusion, metabolic heat, Newton cooling) by the vertex
  rule.  On an axis-aligned box the vertex-rule conduction matrix of Q1 couples a node
  only with its three edge neighbours, with weights −k|cell|/(8h²) along each edge, for
  any aspect ratio; the Gauss rule couples it with all seven other corners, and on flat
  cells with positive in-plane entries.  With the diagonal capacity, perfusion and
  cooling matrices the Newton matrix of the heat equation is then an M-matrix and backward
  Euler keeps the discrete maximum principle (docs/stability.md).  The conduction of P1
  tetrahedra has constant gradients, so the rule changes only the mass-type terms there.
  ``vertex_layers`` takes the rule in the named layers only (Gauss in the others), for
  the flat top layers where the Gauss rule's positive in-plane entries sit.
* ``lumped_capacity: true``: the capacity term ∫ c_F (ϑ − ϑ_n)/Δt δϑ dV is integrated by
  the vertex rule (weights |cell|/n_vertices at the cell's vertices), which makes its
  matrix diagonal (row-sum lumping for P1 tetrahedra and affine Q1 hexahedra).  Backward
  Euler with a consistent capacity matrix undershoots ahead of a steep thermal front when
  Δt is small against h²/diffusivity; the lumped matrix removes that source of
  maximum-principle violations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import ufl

from . import constitutive as cm
from ..config import Physics
from .materials import LawPart, Material, piecewise

__all__ = ["Material", "LawPart", "Switches", "FBarFields", "MixedFields", "BDF2Rate",
           "bdf_coefficients", "vertex_measure", "heat_measures", "cooling_term",
           "coupled_residual"]

#: Reference-cell volumes (basix reference cells) for the vertex rule.
_REFERENCE_VOLUME = {"interval": 1.0, "triangle": 0.5, "tetrahedron": 1.0 / 6.0,
                     "quadrilateral": 1.0, "hexahedron": 1.0}
#: The facet of each cell (for the vertex rule on facet measures).
_FACET = {"tetrahedron": "triangle", "hexahedron": "quadrilateral", "triangle": "interval",
          "quadrilateral": "interval"}


#: The physics switches of a scene are the residual's switches (one record, in config).
Switches = Physics


@dataclass(frozen=True)
class BDF2Rate:
    """The time derivative at t_{n+1} of variable-step BDF2, passed as ``dt``.

    ẏ ≈ a0 (y − y_n) − a2 (y_n − y_{n−1}), with a0 = (1 + 2ω)/(Δt (1 + ω)) and
    a2 = ω²/(Δt (1 + ω)), ω = Δt/Δt_prev; a0 = 1/Δt, a2 = 0 is backward Euler (the first
    step).  The coefficients are constants set every step (:mod:`skin_fenicsx.solve.timescheme`);
    ``u_nm1``, ``theta_nm1`` are the state two levels back.
    """
    a0: Any
    a2: Any
    u_nm1: Any
    theta_nm1: Any


def bdf_coefficients(h: float, h_prev: float | None) -> tuple[float, float, int]:
    """(a0, a2, order) of ẏ ≈ a0 (y − y_n) − a2 (y_n − y_{n−1}).

    Parameters
    ----------
    h
        This step, t_{n+1} − t_n.
    h_prev
        The step before, t_n − t_{n−1}; None: backward Euler (no history).

    Returns
    -------
    tuple
        a0, a2 and the order of the formula.
    """
    if not h_prev:
        return 1.0 / h, 0.0, 1
    w = h / h_prev
    return (1.0 + 2.0 * w) / (h * (1.0 + w)), w * w / (h * (1.0 + w)), 2


def _rate(dt, y, y_n, y_nm1):
    """(y − y_n)/Δt for a Δt constant (backward Euler), the BDF2 difference otherwise."""
    if isinstance(dt, BDF2Rate):
        return dt.a0 * (y - y_n) - dt.a2 * (y_n - y_nm1)
    return (y - y_n) / dt


def _capacity(c_F, th, theta_n, dt):
    """c_F ϑ̇ at the new time level (backward Euler: c_F (ϑ − ϑ_n)/Δt)."""
    if isinstance(dt, BDF2Rate):
        return c_F * _rate(dt, th, theta_n, dt.theta_nm1)
    return c_F * (th - theta_n) / dt


@dataclass(frozen=True)
class FBarFields:
    """The F-bar option's volume field: J̄ now and at the last step, and its test function.

    ``dx`` is the measure of the J̄ term of the averaging equation ∫ (J̄ − J) r dV = 0
    (the cell measure for DG0 J̄, :func:`vertex_measure` for the nodal average).
    ``scale`` (N/mm², one number for the whole mesh, so that a nodal average stays a
    plain volume average across layer interfaces) multiplies that equation so that its
    rows carry a stiffness scale comparable to that of the momentum rows.
    """
    J_bar: Any
    J_bar_n: Any
    r: Any
    dx: Any
    scale: Any = 1.0


@dataclass(frozen=True)
class MixedFields:
    """The mixed option's fields: the dilatation Θ (now, last step, two steps back for
    BDF2), the scaled pressure p̃ = p / ``scale`` and their test functions.

    ``scale`` (N/mm², the largest shear modulus of the scene) makes p̃ dimensionless like
    Θ, so that the rows of the constraint ∫ (J − Θ) δp carry the stiffness scale of the
    momentum rows and the tangent stays symmetric (p = scale · p̃ is a change of unknown).
    """
    Theta: Any
    Theta_n: Any
    p: Any
    q_Theta: Any
    q_p: Any
    scale: Any = 1.0
    Theta_nm1: Any = None


def vertex_measure(measure):
    """``measure`` (a cell or facet measure, same domain, subdomain and data) with the
    vertex rule.

    Points: the vertices of the reference cell of the integral (the cell for ``dx``, its
    facet for ``ds``); weights: its reference volume / number of vertices.  For P1/Q1
    functions a mass-type form integrated so is diagonal.  Given as a custom rule (tuples,
    not arrays, so that the form signature is plain text), because the built-in ``vertex``
    scheme of FFCx 0.5 knows only simplices.
    """
    import basix

    cell = measure.ufl_domain().ufl_cell()
    name = cell.cellname() if measure.integral_type() == "cell" else _FACET[cell.cellname()]
    pts = basix.geometry(getattr(basix.CellType, name))
    w = _REFERENCE_VOLUME[name] / len(pts)
    md = {"quadrature_rule": "custom", "quadrature_degree": 1,
          "quadrature_points": tuple(tuple(float(c) for c in p) for p in pts),
          "quadrature_weights": tuple(w for _ in pts)}
    return measure.reconstruct(metadata=md)


@dataclass(frozen=True)
class _LawTerms:
    """The law-dependent quantities of one :class:`LawPart`: its cell measure, J_ϑ, the
    gradient the energy sees F_m, its stress P_m and the momentum stress P."""
    part: LawPart
    dx: Any
    J_theta: Any
    F_m: Any
    P_m: Any
    P: Any


def _stresses(F, J_theta_of, th, part: LawPart, volumetric: str, fbar):
    """:func:`constitutive.stresses` of the part's law with the volume fields of the
    option (J̄ J_ϑ, with J_ϑ of the plain expression ``theta``, not of the variable ``th``:
    ∂/∂ϑ (entropy, H_e) is then taken at fixed F̄)."""
    if volumetric == "fbar" and fbar is None:
        raise ValueError("volumetric = 'fbar' needs the J̄ field (fbar=FBarFields(...))")
    if volumetric == "mixed" and not isinstance(fbar, MixedFields):
        raise ValueError("volumetric = 'mixed' needs Θ and p (fbar=MixedFields(...))")
    if volumetric == "fbar":
        return cm.stresses(part.law, F, th, part.params, "fbar", J_hat=fbar.J_bar * J_theta_of)
    if volumetric == "mixed":
        return cm.stresses(part.law, F, th, part.params, "mixed", Theta=fbar.Theta,
                           pressure=fbar.scale * fbar.p)
    return cm.stresses(part.law, F, th, part.params, volumetric)


def _law_terms(F, theta, th, mat: Material, dx, volumetric, fbar) -> list[_LawTerms]:
    """:class:`_LawTerms` of each law of ``mat``."""
    out = []
    for part in mat.laws:
        J_theta = part.law.thermal_volume_change(theta, part.params)
        out.append(_LawTerms(part, part.measure(dx), J_theta,
                             *_stresses(F, J_theta, th, part, volumetric, fbar)))
    return out


def _heat_sources(form, th, J, s, dx, mat: Material, sw: Switches, heating: dict):
    """Add −∫ J (Pennes + metabolic supply) s: the supplies per current volume, pulled
    back to the reference volume."""
    supplies = []
    if sw.perfusion:
        supplies.append(cm.pennes_supply(th, mat.rho_b, mat.c_b, mat.omega_b, mat.theta_art))
    if sw.metabolism:
        supplies.append(cm.metabolic_supply(mat.q_met))
        heating["metabolic"] = cm.reference_supply(J, cm.metabolic_supply(mat.q_met))
    if supplies:
        form -= cm.reference_supply(J, sum(supplies)) * s * dx
    return form


def _thermoelastic(form, u, u_n, theta_n, th, laws, s, dt, volumetric, fbar, heating: dict):
    """Add ∫ H_e s, the thermoelastic heating of the rate (F_m − F_m,n)/Δt (mixed: of the
    dilatation rate Θ̇, the only rate the temperature-dependent part of Π sees)."""
    bdf2 = isinstance(dt, BDF2Rate)
    values = []
    for t in laws:
        if volumetric == "mixed":  # F_m = Θ, P_m = ∂Π/∂Θ
            H_e = -th * ufl.diff(t.P_m, th) * _rate(dt, fbar.Theta, fbar.Theta_n,
                                                    fbar.Theta_nm1)
        else:
            F_n = ufl.Identity(len(u)) + ufl.grad(u_n)
            if volumetric == "fbar":
                J_theta_n = t.part.law.thermal_volume_change(theta_n, t.part.params)
                F_n = cm.fbar(F_n, fbar.J_bar_n * J_theta_n)
            F_nm1 = ufl.Identity(len(u)) + ufl.grad(dt.u_nm1) if bdf2 else None
            H_e = cm.thermoelastic_heating(t.P_m, th, _rate(dt, t.F_m, F_n, F_nm1))
        values.append(-H_e)
        form = form + H_e * s * t.dx
    heating["thermoelastic"] = piecewise([t.part for t in laws], values)
    return form


def _momentum(form, laws, v, dx, body_force, J, fbar, volumetric: str):
    """Add ∫ P : Grad δu − ∫ b · δu; with F-bar the J̄ equation (J̄ = an average of the
    mechanical volume change J/J_ϑ: cell mean or nodal); mixed: the Θ and p equations,
    ∫ ∂Π/∂Θ δΘ = 0 and ∫ (J − Θ) δp = 0 (scaled as p̃).  The stress terms of each law
    over its cells."""
    for t in laws:
        form += ufl.inner(t.P, ufl.grad(v)) * t.dx
    if body_force is not None:
        form -= ufl.inner(body_force, v) * dx
    if volumetric == "fbar":
        k = fbar.scale
        form += k * fbar.J_bar * fbar.r * fbar.dx
        for t in laws:
            form -= k * (J / t.J_theta) * fbar.r * t.dx
    if volumetric == "mixed":
        for t in laws:
            form += t.P_m * fbar.q_Theta * t.dx
        form += fbar.scale * (J - fbar.Theta) * fbar.q_p * dx
    return form


def _conduction(form, th, theta_n, C, F, s, dt, dx, sw, layer_tags, laws):
    """Add the capacity and conduction terms of each law over its cells, with the
    quadrature of :func:`heat_measures`."""
    for t in laws:
        p = t.part.params
        Q = cm.heat_flux(t.part.law, F, C, ufl.grad(th), p, pullback=sw.duhamel_pullback)
        dx_h, dx_c = heat_measures(dx, sw, layer_tags, t.part.cells)
        form += (_capacity(t.part.law.capacity(p), th, theta_n, dt) * s * dx_c
                 - ufl.inner(Q, ufl.grad(s)) * dx_h)
    return form


def heat_measures(dx, sw, layer_tags=None, cells=None):
    """(dx_h, dx_c): the measures of the heat equation's conduction and supply terms and of
    its capacity term.

    Gauss quadrature ``dx``, the vertex rule (:func:`vertex_measure`) everywhere with
    ``heat_quadrature: vertex``, or in the cells of the ``vertex_layers`` only (their tags
    from ``layer_tags``, name -> cell tag of ``dx``'s subdomain data) and Gauss in the other
    layers; the capacity by the vertex rule also wherever ``lumped_capacity`` is set.
    ``cells``: the measures restricted to these cell tags (None: every cell)."""
    rule = vertex_measure(dx)
    named = tuple(sw.vertex_layers)
    sub = (lambda m: m) if cells is None else (lambda m: m(tuple(cells)))  # noqa: E731
    if sw.heat_quadrature == "vertex":
        return sub(rule), sub(rule)
    lumped = sw.lumped_capacity
    if not named:
        return sub(dx), sub(rule if lumped else dx)
    if layer_tags is None:
        raise ValueError("physics.vertex_layers needs the layer tags of the cell measure")
    tags = [t for t in layer_tags.values() if cells is None or t in cells]
    vertex = tuple(layer_tags[n] for n in named if layer_tags[n] in tags)
    gauss = tuple(t for name, t in layer_tags.items() if name not in named and t in tags)
    if not gauss:
        dx_h = sub(rule)
    else:
        dx_h = rule(vertex) + dx(gauss) if vertex else dx(gauss)
    return dx_h, (sub(rule) if lumped else dx_h)


def _vertex_cooling(sw, layer_tags) -> bool:
    """Newton cooling by the vertex rule: with ``heat_quadrature: vertex``, or when the top
    layer (the first of ``layer_tags``) is one of the ``vertex_layers``."""
    if sw.heat_quadrature == "vertex":
        return True
    named = sw.vertex_layers
    return bool(named) and layer_tags is not None and next(iter(layer_tags)) in named


def cooling_term(theta, u, s, sw, ds_cool, h, theta_ext, layer_tags=None):
    """∫ h a (ϑ − ϑ_ext) δϑ dA on ``ds_cool``: Newton cooling, with the area ratio a of
    ``sw.area_ratio`` when ``sw.mechanics`` (1 otherwise), by the vertex rule where the top
    layer's heat equation takes it (:func:`_vertex_cooling`)."""
    _, J, C = cm.kinematics(u)
    N = ufl.FacetNormal(ds_cool.ufl_domain())
    if _vertex_cooling(sw, layer_tags):
        ds_cool = vertex_measure(ds_cool)
    ratio = cm.area_ratio(J, C, N, sw.area_ratio if sw.mechanics else "none")
    return cm.newton_cooling_flux(theta, h, theta_ext, ratio) * s * ds_cool


def _surface_heat(form, th, u, s, sw, ds_cool, h, theta_ext, flux_data, ds_flux, layer_tags):
    """Add Newton cooling on ``ds_cool`` (:func:`cooling_term`) and a given flux."""
    if ds_cool is not None:
        form += cooling_term(th, u, s, sw, ds_cool, h, theta_ext, layer_tags)
    if flux_data is not None:
        form += flux_data * s * ds_flux
    return form


def coupled_residual(*, u, theta, u_n, theta_n, v, s, mat: Material, dt, dx, sw: Switches,
                     ds_cool=None, h=None, theta_ext=None, body_force=None, extra_supply=None,
                     flux_data=None, ds_flux=None, fbar: FBarFields | None = None,
                     layer_tags: dict | None = None):
    """The residual form R_u + R_ϑ (+ R_J̄ with the F-bar option).

    Parameters
    ----------
    u, theta
        The unknowns (``u`` may be a zero vector when mechanics is off, ``theta`` a
        constant ϑ0 when temperature is off); ``u_n``, ``theta_n`` the previous step.
    v, s
        Their test functions (None for a field that is not solved).
    mat, sw, dt, dx
        The material (its laws and where each acts, :class:`Material`), physics switches,
        time step (a constant: backward Euler; a :class:`BDF2Rate`: BDF2), cell measure
        (with the layer tags as subdomain data when the laws act on some cells each).
    ds_cool, h, theta_ext
        Cooled boundary measure (or None: no cooling term; the scenes add theirs as a
        boundary, :mod:`skin_fenicsx.model.boundaries.cooling`), film coefficient, ambient
        temperature.
    body_force, extra_supply, flux_data, ds_flux
        Manufactured-solution data: body force, heat supply per reference volume,
        outward referential flux on ``ds_flux``.
    fbar
        J̄ when ``sw.volumetric`` is ``"fbar"`` (:class:`FBarFields`), Θ and p when it is
        ``"mixed"`` (:class:`MixedFields`).
    layer_tags
        Layer name -> cell tag of ``dx``'s subdomain data, top layer first: where
        ``sw.vertex_layers`` takes the vertex rule (:func:`heat_measures`).

    Returns
    -------
    tuple
        (form, dict of diagnostics expressions).
    """
    F, J, C = cm.kinematics(u)
    th = ufl.variable(theta)
    volumetric = sw.volumetric
    if volumetric == "fbar" and isinstance(dt, BDF2Rate):  # (mixed: Θ has its history)
        raise ValueError("BDF2 is not available with the F-bar option (J̄ has no history)")
    laws = _law_terms(F, theta, th, mat, dx, volumetric, fbar)
    form = 0
    heating = {}  # volumetric terms of R_ϑ that may drive ϑ outside its data's range
    if v is not None:
        form = _momentum(form, laws, v, dx, body_force, J, fbar, volumetric)
    if s is not None:
        form = _conduction(form, th, theta_n, C, F, s, dt, dx, sw, layer_tags, laws)
        dx_h, _ = heat_measures(dx, sw, layer_tags)
        form = _heat_sources(form, th, J, s, dx_h, mat, sw, heating)
        if extra_supply is not None:
            form -= extra_supply * s * dx
        if sw.thermoelastic_heating and sw.mechanics:
            form = _thermoelastic(form, u, u_n, theta_n, th, laws, s, dt, volumetric, fbar,
                                  heating)
        form = _surface_heat(form, th, u, s, sw, ds_cool, h, theta_ext, flux_data, ds_flux,
                             layer_tags)
    P = piecewise(mat.laws, [t.P for t in laws])
    return form, _diagnostics(F, J, C, P, volumetric, fbar, heating)


def _diagnostics(F, J, C, P, volumetric, fbar, heating) -> dict:
    """The output expressions of the residual: kinematics, stresses, the volume fields
    of F-bar and mixed, and the heating terms (per reference volume, positive = heating;
    perfusion and cooling only pull ϑ towards ϑ_art and ϑ_ext, so they cannot take it
    outside the range of the data)."""
    out = dict(F=F, J=J, C=C, P=P, sigma=cm.cauchy_stress(P, F), E=cm.green_lagrange(F),
               heating=heating)
    if volumetric == "fbar":
        out["J_bar"] = fbar.J_bar
    if volumetric == "mixed":
        out["pressure"] = fbar.scale * fbar.p
    return out
