"""Arrhenius thermal damage: the published parameter sets, the rate and its step integral.

The damage integral of Henriques & Moritz (1947),

    Ω(X, t) = ∫ A exp(−E_a / (R ϑ(X, τ))) dτ,

accumulates wherever ϑ is at or above a threshold (44 °C by default: below it the
rate is taken as zero).  The two-range models (Weaver & Stoll 1969, Takata 1974) switch
their (A, E_a) at 50 °C.  Each parameter set is stored as its source gives it: E_a in
J/mol, or E_a/R in K.

:func:`step_integral` integrates the rate over one time step exactly for ϑ linear in
time between the two time levels (to round-off): in ϑ the integral is
∫ A exp(−a/ϑ) dϑ / (dϑ/dt) with a = E_a/R, whose antiderivative is
ϑ e^(−a/ϑ) − a E1(a/ϑ); E1 is evaluated by its continued fraction.  Where the rate
changes by less than a factor e² over the step, an 8-point Gauss–Legendre rule is used
instead (relative error below 1e-15).  Linear interpolation in time is second order,
like the BDF2 scheme, and exact for the isothermal and ramp histories of the tests.

:func:`ufl_rate` is the same rate as a UFL expression, for the perfusion feedback
(``physics.damage_perfusion``) in the residual, and :func:`perfusion_factor` the
feedback rules.  Everything here is pure numpy/UFL: no mesh, no dolfinx objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import ufl

__all__ = ["GAS_CONSTANT", "RateRange", "ArrheniusModel", "MODELS", "model_from_config",
           "rate", "step_integral", "ufl_rate", "perfusion_factor", "PERFUSION_RULES"]

#: Molar gas constant, J/(mol K) (CODATA 2018, exact in the SI).
GAS_CONSTANT = 8.314462618
_KELVIN = 273.15


@dataclass(frozen=True)
class RateRange:
    """(A, E_a) of one temperature range, from ``T_from`` (K) up to the next range.

    Give ``Ea`` (J/mol) or ``Ea_over_R`` (K), as the source does.
    """
    T_from: float
    A: float
    Ea: float | None = None
    Ea_over_R: float | None = None

    @property
    def a(self) -> float:
        """E_a / R in K."""
        return self.Ea_over_R if self.Ea_over_R is not None else self.Ea / GAS_CONSTANT

    @property
    def ln_A(self) -> float:
        return math.log(self.A)


@dataclass(frozen=True)
class ArrheniusModel:
    """A damage model: its ranges (lowest first) and where it comes from."""
    name: str
    ranges: tuple[RateRange, ...]
    citation: str

    def describe(self) -> dict:
        """JSON-ready parameters (temperatures in °C, A in 1/s, E_a in J/mol, E_a/R in K)."""
        return dict(model=self.name, citation=self.citation, ranges=[
            dict(from_C=r.T_from - _KELVIN, A_per_s=r.A, Ea_J_per_mol=r.a * GAS_CONSTANT,
                 Ea_over_R_K=r.a, as_published="Ea" if r.Ea is not None else "Ea/R")
            for r in self.ranges])


_SPLIT = 50.0 + _KELVIN  # the two-range models switch at 50 °C

#: The published parameter sets; the ``T_from`` of the lowest range is replaced by the
#: configured threshold (:func:`model_from_config`).
MODELS: dict[str, ArrheniusModel] = {
    # Henriques FC (1947) Studies of thermal injury V. Arch Pathol 43:489-502;
    # E_a given in J/mol (150,000 cal/mol).
    "henriques": ArrheniusModel("henriques", (RateRange(0.0, 3.1e98, Ea=6.28e5),),
                                "Henriques 1947, Arch. Pathol. 43:489-502"),
    # Weaver JA, Stoll AM (1969) Mathematical model of skin exposed to thermal radiation.
    # Aerosp Med 40:24-30; E_a/R in K, split at 50 °C.
    "weaver_stoll": ArrheniusModel("weaver_stoll", (
        RateRange(0.0, 2.185e124, Ea_over_R=93534.9),
        RateRange(_SPLIT, 1.823e51, Ea_over_R=39109.8)),
        "Weaver & Stoll 1969, Aerosp. Med. 40:24-30"),
    # Takata AN (1974) Development of criterion for skin burns. Aerosp Med 45:634-637;
    # E_a/R in K, split at 50 °C.
    "takata": ArrheniusModel("takata", (
        RateRange(0.0, 4.322e64, Ea_over_R=50000.0),
        RateRange(_SPLIT, 9.389e104, Ea_over_R=80000.0)),
        "Takata 1974, Aerosp. Med. 45:634-637"),
}


def model_from_config(name: str, threshold_K: float, A: float | None = None,
                      Ea: float | None = None) -> ArrheniusModel:
    """The model ``name`` with its lowest range starting at ``threshold_K``.

    ``custom``: one range (``A`` 1/s, ``Ea`` J/mol).  A range that starts below the
    threshold starts at it; a range that lies wholly below it is dropped.
    """
    if name == "custom":
        base = ArrheniusModel("custom", (RateRange(0.0, A, Ea=Ea),), "custom (config)")
    else:
        base = MODELS[name]
    ranges = []
    for i, r in enumerate(base.ranges):
        nxt = base.ranges[i + 1].T_from if i + 1 < len(base.ranges) else math.inf
        if nxt <= threshold_K:
            continue
        ranges.append(RateRange(max(r.T_from, threshold_K), r.A, r.Ea, r.Ea_over_R))
    return ArrheniusModel(base.name, tuple(ranges), base.citation)


# --------------------------------------------------------------------------- numpy
def _bounds(model: ArrheniusModel):
    return [(r, r.T_from, model.ranges[i + 1].T_from if i + 1 < len(model.ranges) else np.inf)
            for i, r in enumerate(model.ranges)]


def rate(model: ArrheniusModel, theta) -> np.ndarray:
    """dΩ/dt (1/s) at the temperatures ``theta`` (K)."""
    theta = np.asarray(theta, dtype=float)
    out = np.zeros_like(theta)
    for r, lo, hi in _bounds(model):
        sel = (theta >= lo) & (theta < hi)
        out[sel] = np.exp(r.ln_A - r.a / theta[sel])
    return out


_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


def _one_minus_x_ex_e1(x: np.ndarray) -> np.ndarray:
    """1 − x e^x E1(x) for x ≥ 20, by the even contraction of E1's continued fraction
    (e^x E1(x) = 1/(x + 1 − 1/(x + 3 − 4/(x + 5 − ...)))), evaluated from the tail."""
    tail = np.zeros_like(x)
    for k in range(30, 0, -1):
        tail = k * k / (x + 2 * k + 1 - tail)
    return 1.0 - x / (x + 1.0 - tail)


def _antiderivative(ln_A: float, a: float, theta: np.ndarray) -> np.ndarray:
    """∫ A exp(−a/ϑ) dϑ = A ϑ e^(−a/ϑ) (1 − x e^x E1(x)), x = a/ϑ (up to a constant)."""
    x = a / theta
    return theta * np.exp(ln_A - x) * _one_minus_x_ex_e1(x)


def _mean_rate(ln_A: float, a: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Mean of A exp(−a/ϑ) over ϑ in [lo, hi] (lo < hi; lo = hi gives the rate there)."""
    spread = a * (1.0 / lo - 1.0 / hi)  # ln of the rate ratio over the interval
    out = np.empty_like(lo)
    gauss = spread <= 2.0
    if np.any(gauss):
        l, h = lo[gauss], hi[gauss]
        nodes = 0.5 * (h - l)[:, None] * (_GL_X[None, :] + 1.0) + l[:, None]
        out[gauss] = 0.5 * (np.exp(ln_A - a / nodes) @ _GL_W)
    exact = ~gauss
    if np.any(exact):
        l, h = lo[exact], hi[exact]
        out[exact] = (_antiderivative(ln_A, a, h) - _antiderivative(ln_A, a, l)) / (h - l)
    return out


def step_integral(model: ArrheniusModel, theta0, theta1, dt: float) -> np.ndarray:
    """∫ rate dt over a step of length ``dt`` with ϑ linear from ``theta0`` to ``theta1``
    (K, arrays), exact to round-off."""
    t0 = np.asarray(theta0, dtype=float)
    t1 = np.asarray(theta1, dtype=float)
    lo_all, hi_all = np.minimum(t0, t1), np.maximum(t0, t1)
    span = hi_all - lo_all
    flat = span <= 1e-12 * hi_all  # isothermal to round-off: the rate times dt
    out = np.where(flat, rate(model, 0.5 * (t0 + t1)) * dt, 0.0)
    ramp = ~flat
    for r, r_lo, r_hi in _bounds(model):
        lo = np.maximum(lo_all[ramp], r_lo)
        hi = np.minimum(hi_all[ramp], r_hi)
        inside = hi > lo
        if not np.any(inside):
            continue
        idx = np.flatnonzero(ramp)[inside]
        width = hi[inside] - lo[inside]
        out[idx] += dt * width / span[idx] * _mean_rate(r.ln_A, r.a, lo[inside], hi[inside])
    return out


# ----------------------------------------------------------------------------- UFL
def ufl_rate(model: ArrheniusModel, theta):
    """dΩ/dt as a UFL expression of ``theta`` (K): zero below the lowest range."""
    expr = 0.0
    for r, lo, hi in reversed(_bounds(model)):  # nested conditionals, highest range first
        value = ufl.exp(r.ln_A - r.a / theta)
        expr = ufl.conditional(ufl.ge(theta, lo), value, expr) if math.isinf(hi) else \
            ufl.conditional(ufl.And(ufl.ge(theta, lo), ufl.lt(theta, hi)), value, expr)
    return expr


#: Rules for the perfusion rate ω_b as a function of Ω (``physics.damage_perfusion``).
PERFUSION_RULES = ("none", "stasis", "smooth")


def perfusion_factor(rule: str, omega):
    """ω_b(Ω)/ω_b(0) as a UFL expression of Ω.

    ``stasis``: 0 where Ω ≥ 1 (vascular stasis), 1 elsewhere.
    ``smooth``: 1 − F_d = exp(−Ω), with F_d = 1 − exp(−Ω) the damaged fraction of
    Henriques (1947): perfusion falls in proportion to the damaged fraction.  This is a
    member of the family of damage-dependent perfusion rules (necrosis-dependent
    perfusion of Abraham & Sparrow 2007, Int. J. Heat Mass Transfer 50:2537-2544; the
    rules compared by Schutt & Haemmerich 2008, Med. Phys. 35:3462-3470) without the
    hyperaemic rise that some of them add at small damage.
    """
    if rule == "stasis":
        return ufl.conditional(ufl.lt(omega, 1.0), 1.0, 0.0)
    if rule == "smooth":
        return ufl.exp(-omega)
    raise ValueError(f"perfusion rule {rule!r} is not one of {PERFUSION_RULES[1:]}")
