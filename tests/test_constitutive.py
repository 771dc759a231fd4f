"""The UFL constitutive model of eq. 7 (the neo-Hookean law through the generic stress,
entropy and heating) against closed forms, at random states.  Every registered law's
stress against its own closed form: tests/test_materials.py."""

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI
from petsc4py import PETSc

from skin_fenicsx.model import constitutive as cm
from skin_fenicsx.model.materials import NeoHookean, Parameters

LAW = NeoHookean()


def _params(E, nu, alpha, cF, th0):
    """Eq. 7's parameters (ρ c = cF with c = 1) as a law's :class:`Parameters`."""
    return Parameters(dict(E=E, nu=nu, alpha=alpha, rho=cF, c=1.0, k0=0.445, theta0=th0))


@pytest.fixture(scope="module")
def cube():
    return mesh.create_unit_cube(MPI.COMM_WORLD, 1, 1, 1)


def _value(domain, expr):
    """Mean of a scalar expression over the unit cube (exact for constants)."""
    dx = ufl.Measure("dx", domain=domain, metadata={"quadrature_degree": 0})
    local = fem.assemble_scalar(fem.form(expr * dx))
    return domain.comm.allreduce(local, op=MPI.SUM)


def _random_state(rng):
    F = np.eye(3) + 0.3 * rng.standard_normal((3, 3))
    if np.linalg.det(F) <= 0.2:
        F[:, 0] *= -1
    return F, 300.0 + 60.0 * rng.random()


@pytest.mark.parametrize("seed", range(5))
def test_piola_from_diff_equals_eq8(cube, seed):
    rng = np.random.default_rng(seed)
    Fv, th = _random_state(rng)
    E, nu, alpha, cF, th0 = 10.2, 0.48, 1e-4, 3.6, 310.15
    Fc = fem.Constant(cube, PETSc.ScalarType(Fv))
    F = ufl.variable(Fc)
    theta = fem.Constant(cube, PETSc.ScalarType(th))
    p = _params(E, nu, alpha, cF, th0)
    P = cm.piola_stress(LAW, F, theta, p)
    P8 = LAW.closed_form_piola(Fc, theta, p)
    diff = _value(cube, ufl.inner(P - P8, P - P8))
    scale = _value(cube, ufl.inner(P8, P8))
    assert scale > 1.0
    assert np.sqrt(diff / scale) < 1e-12
    # and in NumPy, independently of UFL, for eq. 8 itself
    lm = E * nu / ((1 + nu) * (1 - 2 * nu))
    m = E / (2 * (1 + nu))
    J = np.linalg.det(Fv)
    FinvT = np.linalg.inv(Fv).T
    kap = lm + 2 * m / 3
    P_np = (lm * np.log(J) - m) * FinvT + m * Fv \
        - 3 * alpha * kap / J * (th - th0) * (1 - np.log(J)) * FinvT
    for i in range(3):
        for j in range(3):
            assert _value(cube, P8[i, j]) == pytest.approx(P_np[i, j], rel=1e-12, abs=1e-12)


def test_entropy_and_thermoelastic_heating(cube):
    """η = −∂Ψ/∂ϑ and H_e = −ϑ ∂P/∂ϑ : Ḟ against hand-derived expressions."""
    rng = np.random.default_rng(7)
    Fv, th = _random_state(rng)
    Fdot = rng.standard_normal((3, 3))
    E, nu, alpha, cF, th0 = 102.0, 0.48, 1e-4, 4.284, 310.15
    F = ufl.variable(fem.Constant(cube, PETSc.ScalarType(Fv)))
    theta = ufl.variable(fem.Constant(cube, PETSc.ScalarType(th)))
    p = _params(E, nu, alpha, cF, th0)
    eta = cm.entropy(LAW, F, theta, p)
    P = cm.piola_stress(LAW, F, theta, p)
    H = cm.thermoelastic_heating(P, theta, fem.Constant(cube, PETSc.ScalarType(Fdot)))
    lm = E * nu / ((1 + nu) * (1 - 2 * nu))
    kap = lm + 2 * (E / (2 * (1 + nu))) / 3
    J = np.linalg.det(Fv)
    eta_np = 3 * alpha * kap * np.log(J) / J + cF * np.log(th / th0)
    dPdT = -3 * alpha * kap / J * (1 - np.log(J)) * np.linalg.inv(Fv).T
    H_np = -th * np.sum(dPdT * Fdot)
    assert _value(cube, eta) == pytest.approx(eta_np, rel=1e-12)
    assert _value(cube, H) == pytest.approx(H_np, rel=1e-10)


def test_duhamel_area_ratio_and_pennes(cube):
    rng = np.random.default_rng(3)
    Fv, th = _random_state(rng)
    g = rng.standard_normal(3)
    C = Fv.T @ Fv
    Cc = fem.Constant(cube, PETSc.ScalarType(C))
    gc = fem.Constant(cube, PETSc.ScalarType(g))
    Q = cm.duhamel_flux(gc, Cc, 0.445)
    Q_np = -0.445 * np.linalg.solve(C, g)
    Fc = fem.Constant(cube, PETSc.ScalarType(Fv))
    Q_law = cm.heat_flux(LAW, Fc, Cc, gc, _params(1.0, 0.3, 0.0, 1.0, 310.0))
    Q_fourier = cm.heat_flux(LAW, Fc, Cc, gc, _params(1.0, 0.3, 0.0, 1.0, 310.0), False)
    for i in range(3):
        assert _value(cube, Q[i]) == pytest.approx(Q_np[i], rel=1e-12)
        assert _value(cube, Q_law[i]) == pytest.approx(Q_np[i], rel=1e-12)
        assert _value(cube, Q_fourier[i]) == pytest.approx(-0.445 * g[i], rel=1e-12)
    N = ufl.as_vector((0.0, 0.0, 1.0))
    J = np.linalg.det(Fv)
    a = cm.area_ratio(fem.Constant(cube, PETSc.ScalarType(J)), Cc, N, "nanson")
    # Nanson: da = J |F^-T N| dA
    assert _value(cube, a) == pytest.approx(J * np.linalg.norm(np.linalg.inv(Fv).T @ [0, 0, 1]),
                                            rel=1e-12)
    assert cm.area_ratio(None, None, None, "none") == 1.0
    q = cm.pennes_supply(th, 1060e-9, 3770e3, 0.00125, 310.15)
    assert q == pytest.approx(1060e-9 * 3770e3 * 0.00125 * (310.15 - th))
